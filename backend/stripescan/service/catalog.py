"""The parts as the API lists them, and their pictures (:mod:`stripescan.service.thumbnails`).

A :class:`PartCatalog` holds ``parts_dir``, the workstation's ``Settings.part_dirs`` (its
parts, then the operator's own; None: the sample parts shipped with the package), and
its locks and thumbnail cache: one per app (``app.state.parts``), none per process.
"""

from __future__ import annotations

import logging
import re
import threading
from collections import OrderedDict
from pathlib import Path

from stripescan.parts import Part, PartDirs, PartError, list_parts, load_part
from stripescan.schemas.common import PART_NAME_PATTERN
from stripescan.schemas.parts import PartPublic, PartsPublic
from stripescan.service.errors import NotFound
from stripescan.service.thumbnails import render_thumbnail

log = logging.getLogger(__name__)
_NAME = re.compile(PART_NAME_PATTERN)
THUMBNAILS_KEPT = 64
"""Thumbnails a catalogue keeps (the least recently used beyond are dropped)."""


class PartCatalog:
    """The parts of one workstation, each loaded once at a time, and their thumbnails.

    Args:
        parts_dir: where the parts are (``Settings.part_dirs``; None: the sample parts).
    """

    def __init__(self, parts_dir: PartDirs = None) -> None:
        self.parts_dir = parts_dir
        self._guard = threading.Lock()
        self._locks: dict[str, threading.Lock] = {}
        self._thumbnails: OrderedDict[tuple[str, int], bytes] = OrderedDict()

    def _lock_of(self, name: str) -> threading.Lock:
        with self._guard:
            return self._locks.setdefault(name, threading.Lock())

    def load(self, name: str) -> Part:
        """:func:`load_part`, one load of a part at a time: a mesh part takes seconds to
        rasterise, and two threads asking for it at once should pay that once (the parts
        cache it). Other parts load meanwhile: a scan of a plate never waits for the
        start-up warming of a mesh part."""
        with self._lock_of(name):
            return load_part(name, parts_dir=self.parts_dir)

    def thumbnail(self, part: Part) -> bytes:
        """:func:`render_thumbnail` of a part, rendered once per manifest file and version."""
        if part.source is None:
            return render_thumbnail(part)
        key = (str(part.source.resolve()), part.source.stat().st_mtime_ns)
        with self._guard:
            if key in self._thumbnails:
                self._thumbnails.move_to_end(key)
                return self._thumbnails[key]
        with self._lock_of(key[0]):
            png = render_thumbnail(load_part(key[0]))
        with self._guard:
            self._thumbnails[key] = png
            while len(self._thumbnails) > THUMBNAILS_KEPT:
                self._thumbnails.popitem(last=False)
        return png

    def find(self, name: str) -> Part:
        """A part by name.

        Raises:
            NotFound: no part of that name (or a broken manifest, or one deleted meanwhile).
        """
        if not _NAME.match(name) or name not in list_parts(parts_dir=self.parts_dir):
            raise NotFound(f"unknown part {name!r}")
        try:
            return self.load(name)
        except (PartError, FileNotFoundError) as exc:
            raise NotFound(f"part {name!r} cannot be loaded: {exc}") from None

    def warm(self, stop: threading.Event | None = None) -> None:
        """Load every part once (a mesh part takes seconds), so the first list is quick.

        Checks ``stop`` between parts, so a shutdown waits for one part at most.
        """
        for name in list_parts(parts_dir=self.parts_dir):
            if stop is not None and stop.is_set():
                return
            try:
                self.load(name)
            except (PartError, FileNotFoundError):
                continue

    def read_parts(self, *, own_dir: Path | None = None) -> PartsPublic:
        """Every part that loads (a broken manifest is logged and left out)."""
        data = []
        for name in list_parts(parts_dir=self.parts_dir):
            try:
                data.append(part_public(self.load(name), own_dir=own_dir))
            except (PartError, FileNotFoundError) as exc:
                log.warning("part %s left out: %s", name, exc)
        return PartsPublic(data=data, count=len(data))


def part_public(part: Part, *, own_dir: Path | None = None) -> PartPublic:
    """The API's view of a part; ``own_dir``: where the operator's own parts are."""
    own = (own_dir is not None and part.source is not None
           and part.source.resolve().parent == own_dir.resolve())
    url = f"/api/parts/{part.name}/thumbnail.png"
    if own and part.source is not None:  # a name deleted and added again: a new picture
        url += f"?v={part.source.stat().st_mtime_ns}"
    return PartPublic(**part.summary(), thumbnail_url=url, user=own)
