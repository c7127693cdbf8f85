"""The parts as the API lists them, and their pictures (:mod:`stripescan.api.thumbnails`).

Every function takes ``parts_dir``, the workstation's ``Settings.part_dirs`` (its
parts, then the operator's own); None means the sample parts shipped with the package.
"""

from __future__ import annotations

import functools
import logging
import re
import threading
from pathlib import Path

from stripescan.api.errors import NotFound
from stripescan.api.schemas import PART_NAME_PATTERN, PartPublic, PartsPublic
from stripescan.api.thumbnails import render_thumbnail
from stripescan.parts import Part, PartDirs, PartError, list_parts, load_part

log = logging.getLogger(__name__)
_NAME = re.compile(PART_NAME_PATTERN)
_LOCKS_GUARD = threading.Lock()
_LOCKS: dict[tuple[str, str], threading.Lock] = {}


def _lock_of(name: str, parts_dir: PartDirs) -> threading.Lock:
    with _LOCKS_GUARD:
        return _LOCKS.setdefault((str(parts_dir), name), threading.Lock())


def load(name: str, *, parts_dir: PartDirs = None) -> Part:
    """:func:`load_part`, one load of a part at a time: a mesh part takes seconds to
    rasterise, and two threads asking for it at once should pay that once (the parts
    cache it). Other parts load meanwhile: a scan of a plate never waits for the
    start-up warming of a mesh part."""
    with _lock_of(name, parts_dir):
        return load_part(name, parts_dir=parts_dir)


def part_thumbnail(part: Part) -> bytes:
    """:func:`render_thumbnail` of a part, rendered once per manifest file and version."""
    if part.source is None:
        return render_thumbnail(part)
    return _cached(str(part.source.resolve()), part.source.stat().st_mtime_ns)


@functools.lru_cache(maxsize=64)
def _cached(manifest: str, mtime_ns: int) -> bytes:
    with _lock_of(manifest, None):
        part = load_part(manifest)
    return render_thumbnail(part)


def part_public(part: Part, *, own_dir: Path | None = None) -> PartPublic:
    """The API's view of a part; ``own_dir``: where the operator's own parts are."""
    own = (own_dir is not None and part.source is not None
           and part.source.resolve().parent == own_dir.resolve())
    url = f"/api/parts/{part.name}/thumbnail.png"
    if own and part.source is not None:  # a name deleted and added again: a new picture
        url += f"?v={part.source.stat().st_mtime_ns}"
    return PartPublic(**part.summary(), thumbnail_url=url, user=own)


def find_part(name: str, *, parts_dir: PartDirs = None) -> Part:
    """A part by name.

    Raises:
        NotFound: no part of that name in ``parts_dir`` (or a broken manifest).
    """
    if not _NAME.match(name) or name not in list_parts(parts_dir=parts_dir):
        raise NotFound(f"unknown part {name!r}")
    try:
        return load(name, parts_dir=parts_dir)
    except PartError as exc:
        raise NotFound(f"part {name!r} cannot be loaded: {exc}") from None


def warm(stop: threading.Event | None = None, *, parts_dir: PartDirs = None) -> None:
    """Load every part once (a mesh part takes seconds), so the first list is quick.

    Checks ``stop`` between parts, so a shutdown waits for one part at most.
    """
    for name in list_parts(parts_dir=parts_dir):
        if stop is not None and stop.is_set():
            return
        try:
            load(name, parts_dir=parts_dir)
        except PartError:
            continue


def read_parts(*, parts_dir: PartDirs = None, own_dir: Path | None = None) -> PartsPublic:
    """Every part that loads (a broken manifest is logged and left out)."""
    data = []
    for name in list_parts(parts_dir=parts_dir):
        try:
            data.append(part_public(load(name, parts_dir=parts_dir), own_dir=own_dir))
        except PartError as exc:
            log.warning("part %s left out: %s", name, exc)
    return PartsPublic(data=data, count=len(data))
