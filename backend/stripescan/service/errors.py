"""What the service refuses, by kind; create_app maps each kind to its HTTP status."""

from __future__ import annotations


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
