"""The parts as the API lists them, and their pictures (hill-shaded height maps).

Every function takes ``parts_dir``, the workstation's ``Settings.part_dirs`` (its
parts, then the operator's own); None means the sample parts shipped with the package.
"""

from __future__ import annotations

import functools
import logging
import re
import threading
from pathlib import Path

import cv2
import numpy as np

from stripescan.api.errors import NotFound
from stripescan.api.schemas import PART_NAME_PATTERN, PartPublic, PartsPublic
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


THUMBNAIL_PX = 192
"""Length of the thumbnail's long side, px."""


def render_thumbnail(part: Part, *, size_px: int = THUMBNAIL_PX) -> bytes:
    """PNG of the part seen from above: height in colour (viridis), lit from the upper left.

    Image rows run along the scan direction (part y), columns along the laser line (x).
    """
    sx, sy = part.size_mm
    cell = max(sx, sy) / size_px
    cols = max(2, round(sx / cell))
    rows = max(2, round(sy / cell))
    x = np.linspace(-sx / 2, sx / 2, cols)
    y = np.linspace(0.0, sy, rows)
    z = part.height(x[None, :], y[:, None])
    on = np.isfinite(z)
    z = np.where(on, z, np.nanmin(z) if on.any() else 0.0)
    dz_dy, dz_dx = np.gradient(z, cell)
    normal = np.stack([-dz_dx, -dz_dy, np.ones_like(z)], axis=-1)
    normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
    light = np.array([-1.0, -1.0, 1.5])
    shade = np.clip(normal @ (light / np.linalg.norm(light)), 0.0, 1.0)
    lo, hi = float(z.min()), float(z.max())
    level = ((z - lo) / (hi - lo) * 255.0) if hi > lo else np.full_like(z, 128.0)
    color = cv2.applyColorMap(level.astype(np.uint8), cv2.COLORMAP_VIRIDIS).astype(np.float64)
    picture = color * (0.35 + 0.65 * shade[..., None])
    picture[~on] = (24.0, 24.0, 24.0)
    ok, buf = cv2.imencode(".png", np.clip(picture, 0, 255).astype(np.uint8))
    if not ok:
        raise RuntimeError(f"PNG encoding of the thumbnail of {part.name} failed")
    return buf.tobytes()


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
