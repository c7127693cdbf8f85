"""One atomic write for the whole package: a reader sees the old file or the new one.

Every writer of a file that must never be seen half written goes through here:
the bytes go to a temporary file beside the target, named
``.<target name>.<16 hex>.tmp`` (a new name for each call, created exclusively, so
two writers of one file never share a temporary), with the mode a plain ``open``
gives (``0o666`` less the umask, not ``mkstemp``'s ``0o600``); the file is
flushed and fsynced, renamed over the target (``os.replace``), and the folder is
fsynced so the rename itself survives a power cut. A writer that fails, or is
killed, leaves the old file intact; a kill leaves its temporary behind, which
:func:`sweep` removes at the next start (it recognises exactly the names
:func:`temp_path` makes, and those of the helpers this module replaced).

Standard library only, so every unit may import it (tests/test_layers.py).
"""

from __future__ import annotations

import json
import os
import re
import secrets
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any

TEMP_SUFFIX = ".tmp"
TEMP_RE = re.compile(r"^\.(?P<target>.+?)(?:\.(?P<token>[0-9a-f]{16}|[a-z0-9_]{8}))?\.tmp$")
"""The temporary names: this module's ``.<target>.<16 hex>.tmp``, and the names the
helpers it replaced made (``.<target>.tmp``, ``mkstemp``'s ``.<target>.<8>.tmp``),
so a data folder an earlier version left is swept too."""

_FLAGS = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0)


def temp_path(path: str | os.PathLike[str]) -> Path:
    """A fresh temporary name beside ``path`` (not created)."""
    path = Path(path)
    return path.with_name(f".{path.name}.{secrets.token_hex(8)}{TEMP_SUFFIX}")


def is_temp_name(name: str) -> bool:
    """Whether a file name is one of the temporary names of :data:`TEMP_RE`."""
    return TEMP_RE.match(name) is not None


def fsync_dir(folder: str | os.PathLike[str]) -> None:
    """Make the renames in ``folder`` durable (skipped where a folder cannot be opened)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def publish(tmp: str | os.PathLike[str], path: str | os.PathLike[str]) -> Path:
    """Rename a temporary file, already written and fsynced, over ``path``; then fsync
    the folder. For writers that keep the file open past the rename (a growing
    cloud.ply); the others use :func:`open_atomic` or the ``write_*`` functions."""
    path = Path(path)
    os.replace(tmp, path)
    fsync_dir(path.parent)
    return path


@contextmanager
def open_atomic(path: str | os.PathLike[str], mode: str = "wb", *,
                newline: str | None = None) -> Iterator[IO[Any]]:
    """A file object to write ``path`` through; the target is replaced when the block
    ends without an error (and left as it was, the temporary removed, when it raises).

    Args:
        path: the file to write (its folder must exist).
        mode: ``"wb"`` (bytes) or ``"w"`` (UTF-8 text).
        newline: for text, as :func:`open`'s (``""`` for csv).
    """
    if mode not in ("wb", "w"):
        raise ValueError(f"mode must be 'wb' or 'w', not {mode!r}")
    path = Path(path)
    tmp = temp_path(path)
    fd = os.open(tmp, _FLAGS, 0o666)
    try:
        if mode == "w":
            f: IO[Any] = os.fdopen(fd, "w", encoding="utf-8", newline=newline)
        else:
            f = os.fdopen(fd, "wb")
    except BaseException:
        os.close(fd)
        tmp.unlink(missing_ok=True)
        raise
    try:
        with f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        publish(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Replace ``path`` with ``data``, atomically."""
    with open_atomic(path, "wb") as f:
        f.write(data)
    return Path(path)


def write_text(path: str | os.PathLike[str], text: str, *, newline: str | None = None) -> Path:
    """Replace ``path`` with ``text`` (UTF-8), atomically."""
    with open_atomic(path, "w", newline=newline) as f:
        f.write(text)
    return Path(path)


def write_json(path: str | os.PathLike[str], payload: Any, *, indent: int | None = 2,
               default: Callable[[Any], Any] | None = None) -> Path:
    """Replace ``path`` with ``payload`` as JSON and a final newline, atomically.

    The JSON is made before the file is touched: a payload that does not serialise
    raises and leaves the old file (and no temporary).
    """
    return write_text(path, json.dumps(payload, indent=indent, default=default) + "\n")


def sweep(folder: str | os.PathLike[str], *, depth: int = 0) -> list[Path]:
    """Remove the temporary files (:func:`is_temp_name`) a killed writer left in
    ``folder`` and its subfolders down to ``depth`` levels (links not followed).
    Call it only where nobody writes at the time (at start-up). Returns what it removed."""
    removed: list[Path] = []
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return removed
    for entry in entries:
        try:
            if entry.is_dir(follow_symlinks=False):
                if depth > 0:
                    removed += sweep(entry.path, depth=depth - 1)
            elif is_temp_name(entry.name) and entry.is_file(follow_symlinks=False):
                os.unlink(entry.path)
                removed.append(Path(entry.path))
        except OSError:
            continue
    return removed
