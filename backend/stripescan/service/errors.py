"""What the service refuses, by kind (create_app maps each kind to its HTTP status),
and what a failed write of the run store raises and says."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

from stripescan.store import DB_ERRORS, db_message


class NotFound(LookupError):
    """No such run, part or file: 404 with the message."""


class Gone(NotFound):
    """A file that was there and was deleted on purpose (its run's metrics stay): 410."""


class InvalidRequest(ValueError):
    """A request the state of the world refuses: 422 naming the field."""

    def __init__(self, field_name: str, message: str) -> None:
        super().__init__(f"{field_name}: {message}")
        self.field = field_name


class Unavailable(RuntimeError):
    """The workstation cannot do it now (shutting down, model missing): 503.

    Args:
        message: why, one line.
        retry_after_s: when to try again (a ``Retry-After`` header), if it is known.
    """

    def __init__(self, message: str, *, retry_after_s: int | None = None) -> None:
        super().__init__(message)
        self.retry_after_s = retry_after_s


STORAGE_ERRORS: tuple[type[Exception], ...] = (OSError, *DB_ERRORS)
"""What a failed write of a run's files or of the history raises."""


def storage_error(exc: Exception) -> str:
    """Why the run store could not be written, in one line."""
    if isinstance(exc, OSError):
        where = f" ({exc.filename})" if exc.filename else ""
        return f"could not write the run's data: {exc.strerror or exc}{where}"
    return f"could not write the run database: {db_message(exc)}"


@contextmanager
def writing() -> Iterator[None]:
    """Turn a storage failure of a request into 503 (Unavailable) with the reason."""
    try:
        yield
    except STORAGE_ERRORS as exc:
        raise Unavailable(storage_error(exc)) from None
