"""Own parts: an STL or a height map, with a material preset, made into a part manifest.

The geometry becomes the part's height grid (``<name>.npy``, heights in mm, NaN where
there is no surface) beside its manifest (``<name>.toml``, ``kind = "heightmap"``), so
the part loads like a sample part and its truth is that grid:

- STL (binary or ASCII, mm): the top surface seen from +z is rasterised on a grid of
  ``cell_mm`` (:func:`stripescan.parts.heightfield.rasterise_top`); the mesh is placed
  with its footprint centred on x = 0, starting at y = 0, its lowest point on the stage
  top (z = 0). Watertightness is not required.
- height map: a 8/16-bit gray PNG (full scale = ``height_mm``) or a 2-D ``.npy`` of
  heights in mm; image row 0 is y = 0, each pixel ``cell_mm`` apart.

Everything here raises :class:`UploadError` with a message saying what is wrong.
"""

from __future__ import annotations

import io
import json
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import IO

import numpy as np
import numpy.typing as npt

from stripescan import atomic
from stripescan.imageheader import HeaderError, check_image, check_npy
from stripescan.parts.heightfield import raster_cells, rasterise_top
from stripescan.parts.manifest import Part, PartError, read_manifest
from stripescan.parts.material import PRESETS

Array = npt.NDArray[np.float64]
MAX_GRID_POINTS = 4_000_000
"""Most grid points of a part's height grid (2000 x 2000)."""
MAX_RASTER_CELLS = 12 * MAX_GRID_POINTS
"""Most grid points the STL rasteriser may evaluate, counted from the triangles' bounding
boxes before it starts (:func:`stripescan.parts.heightfield.raster_cells`): a closed mesh
covers its footprint about twice (top and bottom) and a triangle's window is up to four
times its box, so a mesh of the largest grid needs at most about 8 x; 48 M points take
about 2 s of CPU (about 40 ns each), where 300 overlapping triangles across the whole
footprint asked for 52 s."""
_STL_RECORD = np.dtype([("normal", "<f4", 3), ("v", "<f4", (3, 3)), ("attr", "<u2")])
_VERTEX = re.compile(rb"vertex\s+(\S+)\s+(\S+)\s+(\S+)")


class UploadError(ValueError):
    """An uploaded part refused; the message says what is wrong."""


@dataclass(frozen=True)
class Envelope:
    """What the sensor sees: the laser line's length at each height above the stage.

    Attributes:
        z_mm: (K,) ascending heights above the stage top, mm.
        width_mm: (K,) length of the laser line the camera sees at each height, mm.
    """

    z_mm: Array
    width_mm: Array

    def check(self, size_x_mm: float, height_mm: float) -> None:
        """Refuse a part wider than the line at its top, or higher than the view."""
        top = float(self.z_mm[-1])
        if height_mm > top:
            raise UploadError(f"the part is {height_mm:.1f} mm high: the sensor sees up to "
                              f"{top:.1f} mm above the stage")
        width = float(np.interp(height_mm, self.z_mm, self.width_mm))
        if size_x_mm > width:
            raise UploadError(
                f"the part is {size_x_mm:.1f} mm wide (x, along the laser line): at its "
                f"height of {height_mm:.1f} mm the sensor sees {width:.1f} mm")


def read_stl(data: bytes, *, max_triangles: int) -> Array:
    """The triangles of a binary or ASCII STL file, (N, 3, 3) float64 (triangle,
    corner, xyz), as written (mm)."""
    if not data.strip():
        raise UploadError("the file is empty")
    count = int(np.frombuffer(data, "<u4", 1, 80)[0]) if len(data) >= 84 else -1
    if count >= 0 and len(data) == 84 + 50 * count:
        if count > max_triangles:
            raise UploadError(f"the STL has {count} triangles: at most {max_triangles} accepted")
        tri = np.frombuffer(data, _STL_RECORD, count, 84)["v"].astype(np.float64)
    elif data.lstrip()[:5].lower() == b"solid":
        tri = _ascii_stl(data, max_triangles)
    else:
        raise UploadError(
            f"not an STL file: not ASCII (no 'solid' at its start) and its size, {len(data)} "
            "bytes, is not a binary STL's 84 + 50 bytes per declared triangle")
    if tri.shape[0] == 0:
        raise UploadError("the STL holds no triangles")
    if not np.isfinite(tri).all():
        raise UploadError("the STL has vertices that are not finite numbers")
    return tri


def _ascii_stl(data: bytes, max_triangles: int) -> Array:
    facets = data.count(b"endfacet")
    if facets > max_triangles:
        raise UploadError(f"the STL has {facets} triangles: at most {max_triangles} accepted")
    found = _VERTEX.findall(data)
    if len(found) != 3 * facets:
        raise UploadError(f"not a valid ASCII STL: {facets} facets but {len(found)} vertices "
                          "(3 per facet expected)")
    try:
        values = np.array(found, dtype=np.float64)
    except ValueError:
        raise UploadError("not a valid ASCII STL: a vertex coordinate is not a number") from None
    return values.reshape(-1, 3, 3)


def _grid_size(size_x: float, size_y: float, cell_mm: float) -> tuple[int, int]:
    nx = int(np.ceil(size_x / cell_mm - 1e-9)) + 1
    ny = int(np.ceil(size_y / cell_mm - 1e-9)) + 1
    if nx * ny > MAX_GRID_POINTS:
        raise UploadError(f"{size_x:.1f} x {size_y:.1f} mm at a pitch of {cell_mm:g} mm is "
                          f"{nx} x {ny} grid points: at most {MAX_GRID_POINTS} (use a coarser "
                          "pitch)")
    return nx, ny


def centred_mesh(tri: Array) -> Array:
    """The triangles moved as :func:`stl_heights` moves them (footprint centred on x = 0,
    starting at y = 0, lowest point at z = 0): the part's frame."""
    lo, hi = tri.reshape(-1, 3).min(axis=0), tri.reshape(-1, 3).max(axis=0)
    return tri - np.array([(lo[0] + hi[0]) / 2, lo[1], lo[2]])


def stl_bytes(tri: Array) -> bytes:
    """(T, 3, 3) triangles as a binary STL (normals from the winding)."""
    t = np.asarray(tri, dtype=np.float32).reshape(-1, 3, 3)
    n = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)
    rec = np.zeros(len(t), dtype=[("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")])
    rec["n"], rec["v"] = n, t
    head = b"stripescan own part, the part's frame".ljust(80, b" ")
    return head + np.uint32(len(t)).tobytes() + rec.tobytes()


def stl_heights(tri: Array, *, cell_mm: float) -> Array:
    """The height grid (ny, nx) of a mesh's top surface, mm: the mesh moved so that its
    footprint is centred on x = 0 and starts at y = 0, its lowest point at z = 0; grid
    point [i, j] is (x, y) = (-(nx - 1) cell / 2 + j cell, i cell)."""
    lo, hi = tri.reshape(-1, 3).min(axis=0), tri.reshape(-1, 3).max(axis=0)
    size_x, size_y = float(hi[0] - lo[0]), float(hi[1] - lo[1])
    if min(size_x, size_y) < 1.0:
        raise UploadError(f"the mesh's footprint is {size_x:.2f} x {size_y:.2f} mm: at least "
                          "1 mm each way (STL units are mm)")
    nx, ny = _grid_size(size_x, size_y, cell_mm)
    half = (nx - 1) * cell_mm / 2
    moved = centred_mesh(tri)
    ranges = {"x_range": (-half, half), "y_range": (0.0, (ny - 1) * cell_mm)}
    work = raster_cells(moved, cell_mm=cell_mm, **ranges)
    if work > MAX_RASTER_CELLS:
        raise UploadError(
            f"the STL's {len(tri)} triangles cover {work} grid points in all (their bounding "
            f"boxes at a pitch of {cell_mm:g} mm): at most {MAX_RASTER_CELLS} accepted (large "
            "overlapping triangles; use a coarser pitch)")
    grid = rasterise_top(moved, cell_mm=cell_mm, **ranges)
    if not np.isfinite(grid.z_mm).any():
        raise UploadError("the mesh has no surface seen from above (all its triangles are "
                          "vertical)")
    with np.errstate(invalid="ignore"):  # the lowest point is z = 0: clip its rounding
        return np.where(grid.z_mm < 0, 0.0, grid.z_mm)


def heightmap_heights(data: bytes, *, file_name: str, height_mm: float | None) -> Array:
    """A height map's heights (rows, cols), mm: a ``.npy`` of heights in mm, or a gray
    PNG whose full scale (255 or 65535) is ``height_mm``."""
    if not data:
        raise UploadError("the file is empty")
    if file_name.lower().endswith(".npy"):
        try:
            check_npy(data)  # before np.load allocates what the header claims
        except HeaderError as exc:
            raise UploadError(str(exc)) from None
        try:
            raw = np.load(io.BytesIO(data), allow_pickle=False)
        except (ValueError, OSError, EOFError) as exc:
            raise UploadError(f"not a readable .npy array ({exc})") from None
        z = raw.astype(np.float64)
    else:
        z = _png_heights(data, height_mm)
    if z.ndim != 2 or min(z.shape) < 2:
        raise UploadError(f"the height map must be a 2-D array of at least 2 x 2, got shape "
                          f"{list(z.shape)}")
    if np.isinf(z).any():
        raise UploadError("the height map has infinite heights")
    if not np.isfinite(z).any():
        raise UploadError("the height map has no finite height")
    if np.nanmin(z) < 0:
        raise UploadError(f"the height map dips below the stage top (min {np.nanmin(z):.3f} mm)")
    return z


def _png_heights(data: bytes, height_mm: float | None) -> Array:
    import cv2

    try:  # the kind from the bytes, the size from the header, before any decode
        check_image(data, accept=("PNG",))
    except HeaderError as exc:
        raise UploadError(str(exc)) from None
    try:
        img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    except cv2.error:
        img = None
    if img is None:
        raise UploadError("not a readable image (a gray 8/16-bit PNG or a .npy is expected)")
    if img.ndim != 2:
        raise UploadError("the height map image must be gray (one channel)")
    if img.dtype not in (np.uint8, np.uint16):
        raise UploadError(f"the height map image is {img.dtype}: 8 or 16 bit expected")
    if height_mm is None or not height_mm > 0:
        raise UploadError("height_mm: a PNG height map needs its full-scale height, mm (> 0)")
    full = 255.0 if img.dtype == np.uint8 else 65535.0
    return np.asarray(img, dtype=np.float64) * (height_mm / full)


@dataclass(frozen=True)
class PartSpec:
    """What an own part is besides its geometry.

    Attributes:
        name: the part's name, ``[a-z0-9_]{1,64}``.
        material: a preset of :data:`stripescan.parts.PRESETS`.
        cell_mm: the grid's pitch, mm.
        scan_range_mm: (start, stop) of a full scan, mm (None: the whole length).
        step_mm: the profile spacing of a scan, mm.
        description: text for people.
    """

    name: str
    material: str
    cell_mm: float
    scan_range_mm: tuple[float, float] | None = None
    step_mm: float = 0.2
    description: str = ""


def check_spec(spec: PartSpec) -> None:
    """Refuse a spec no manifest could hold, before any geometry is read."""
    if not re.fullmatch(r"[a-z0-9_]{1,64}", spec.name):
        raise UploadError(f"name: must match [a-z0-9_]{{1,64}}, got {spec.name!r}")
    if spec.material not in PRESETS:
        raise UploadError(f"material: unknown preset {spec.material!r} (known: "
                          f"{', '.join(sorted(PRESETS))})")
    if not 0.01 <= spec.cell_mm <= 5.0:
        raise UploadError(f"pitch_mm: must be within [0.01, 5] mm, got {spec.cell_mm:g}")


def write_part(directory: Path, spec: PartSpec, z_mm: Array, *,
               envelope: Envelope | None = None, mesh: Array | None = None) -> Part:
    """Write the height grid and its manifest into ``directory`` and load the part back;
    nothing is left behind when it is refused.

    Args:
        directory: where the operator's parts are kept.
        spec: the part's name, material, pitch and scan range.
        z_mm: (rows, cols) heights, mm, row i at y = i cell, NaN: no surface.
        envelope: the sensor's field of view and depth range the part must fit.
        mesh: (T, 3, 3) the triangles the grid was rasterised from, in the part's frame
            (:func:`centred_mesh`), kept as ``<name>.stl`` beside it: the part can then
            turn on the simulated turntable (None: a height map upload, no mesh).
    """
    check_spec(spec)
    rows, cols = z_mm.shape
    size = ((cols - 1) * spec.cell_mm, (rows - 1) * spec.cell_mm)
    _grid_size(*size, spec.cell_mm)
    if envelope is not None:
        envelope.check(size[0], float(np.nanmax(z_mm)))
    start, stop = spec.scan_range_mm if spec.scan_range_mm is not None else (0.0, size[1])
    directory.mkdir(parents=True, exist_ok=True)
    grid_path, manifest = directory / f"{spec.name}.npy", directory / f"{spec.name}.toml"
    mesh_path = directory / f"{spec.name}.stl"
    _atomic(grid_path, lambda f: np.save(f, z_mm.astype(np.float32)))
    if mesh is not None:
        _atomic(mesh_path, lambda f: f.write(stl_bytes(mesh)))
    text = "\n".join([
        f"name = {toml_string(spec.name)}",
        f"description = {toml_string(spec.description)}",
        f"size_mm = [{size[0]!r}, {size[1]!r}]", "", "[geometry]", 'kind = "heightmap"',
        f"file = {toml_string(grid_path.name)}", f"cell_mm = {spec.cell_mm!r}",
        *([f"mesh = {toml_string(mesh_path.name)}"] if mesh is not None else []),
        "height_mm = 1.0", "base_mm = 0.0", "", "[material]",
        f"preset = {toml_string(spec.material)}", "", "[scan]", f"start_mm = {start!r}",
        f"stop_mm = {stop!r}", f"step_mm = {spec.step_mm!r}", ""])
    try:
        _atomic(manifest, lambda f: f.write(text.encode("utf-8")))
        return read_manifest(manifest)
    except PartError as exc:
        manifest.unlink(missing_ok=True)
        grid_path.unlink(missing_ok=True)
        mesh_path.unlink(missing_ok=True)
        raise UploadError(str(exc).removeprefix(f"{manifest.name}: ")) from None


def toml_string(text: str) -> str:
    """``text`` as a TOML basic string, UTF-8 as is: JSON's quoting, minus what TOML
    reads otherwise (JSON escapes non-ASCII text as UTF-16 surrogate pairs, which TOML
    refuses; TOML refuses a raw DEL)."""
    return json.dumps(text, ensure_ascii=False).replace("\x7f", "\\u007f")


def _atomic(path: Path, write: Callable[[IO[bytes]], object]) -> None:
    """Write a file through a temporary file renamed over ``path`` (:mod:`stripescan.atomic`)."""
    with atomic.open_atomic(path, "wb") as f:
        write(f)
