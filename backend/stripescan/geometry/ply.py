"""PLY files of clouds and meshes, through plyfile: binary little-endian (default) or ASCII.

Every header is plyfile's (``PlyData.header``) and starts with ``comment units mm``;
plyfile writes the binary point clouds whole. Bodies that plyfile writes record by
record in Python are written with numpy instead: a binary mesh byte for byte as
plyfile writes it, ASCII with exact round-trip formats (docs/benchmarks.md: a
1.04 M-face binary mesh takes plyfile 5.3 s and numpy 0.25 s; 50 k ASCII points
5.0 s and 0.63 s). Every file is written atomically: to a
temporary file beside the target, flushed and fsynced, then renamed over it; a
reader never sees half a file. :class:`PlyPointAppender` grows one binary cloud in
place instead (a scan's cloud.ply), so each flush costs only the new points.

Property types follow the numpy dtype: float64 -> double, float32 -> float,
int8/16/32 and uint8/16/32 -> char/short/int and uchar/ushort/uint, bool -> uchar.
PLY has no 64-bit integer, so int64 and uint64 are written as int and uint when
their values fit (ValueError otherwise).

:func:`read_ply_points` and :func:`read_ply_mesh` read such files (and other
writers' triangle meshes) back through plyfile.
"""

from __future__ import annotations

import io
import os
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import IO, Any

import numpy as np
import numpy.typing as npt
from plyfile import PlyData, PlyElement, PlyParseError

from stripescan import atomic

_ASCII_FORMATS: dict[str, str] = {"f8": "%.17g", "f4": "%.9g"}
UNITS_COMMENT = "units mm"
"""The first header comment of every file written: coordinates are mm."""


def write_ply_points(
    path: str | os.PathLike[str],
    points: npt.ArrayLike,
    *,
    properties: Mapping[str, npt.ArrayLike] | None = None,
    binary: bool = True,
    comments: tuple[str, ...] = (),
) -> Path:
    """Write a point cloud as PLY: element ``vertex`` with x, y, z and extra properties.

    Args:
        path: the file to write (replaced atomically).
        points: (N, 3) coordinates, mm; float64 stays double, float32 stays float.
        properties: per-point values by name, each (N,), e.g. ``asw_px``,
            ``exposure_ms``, ``intensity``, ``frame``.
        binary: binary little-endian when True, ASCII when False.
        comments: header comment lines (no newlines).

    Returns:
        The path written.
    """
    vertex = _structured(_vertex_columns(points, None, properties))
    return _write(path, vertex, None, binary=binary, comments=comments)


def write_ply_mesh(
    path: str | os.PathLike[str],
    vertices: npt.ArrayLike,
    faces: npt.ArrayLike,
    *,
    normals: npt.ArrayLike | None = None,
    properties: Mapping[str, npt.ArrayLike] | None = None,
    binary: bool = True,
    comments: tuple[str, ...] = (),
) -> Path:
    """Write a triangle mesh as PLY: ``vertex`` (x, y, z[, nx, ny, nz]) and ``face``.

    Args:
        path: the file to write (replaced atomically).
        vertices: (N, 3) coordinates, mm.
        faces: (M, 3) vertex indices (any integer type), written as
            ``property list uchar int vertex_indices``.
        normals: (N, 3) per-vertex unit normals, written as nx, ny, nz.
        properties: per-vertex values by name, each (N,).
        binary: binary little-endian when True, ASCII when False.
        comments: header comment lines (no newlines).

    Returns:
        The path written.
    """
    columns = _vertex_columns(vertices, normals, properties)
    n = columns[0][1].shape[0]
    tri = np.asarray(faces)
    if tri.size == 0:
        tri = tri.reshape(0, 3)
    if tri.ndim != 2 or tri.shape[1] != 3 or not np.issubdtype(tri.dtype, np.integer):
        raise ValueError(f"faces must be an (M, 3) integer array, got {tri.shape} {tri.dtype}")
    if tri.size and (tri.min() < 0 or tri.max() >= n):
        raise ValueError(f"faces index vertices outside 0..{n - 1}")
    return _write(path, _structured(columns), tri.astype(np.int32), binary=binary,
                  comments=comments)


# -- building blocks ------------------------------------------------------------

Column = tuple[str, npt.NDArray[np.generic]]


def _vertex_columns(
    points: npt.ArrayLike,
    normals: npt.ArrayLike | None,
    properties: Mapping[str, npt.ArrayLike] | None,
) -> list[Column]:
    xyz = np.asarray(points)
    if xyz.ndim != 2 or xyz.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {xyz.shape}")
    if xyz.dtype != np.float32:
        xyz = xyz.astype(np.float64)
    n = xyz.shape[0]
    columns: list[Column] = [(name, xyz[:, k]) for k, name in enumerate("xyz")]
    if normals is not None:
        nrm = np.asarray(normals, dtype=xyz.dtype)
        if nrm.shape != (n, 3):
            raise ValueError(f"normals must have shape ({n}, 3), got {nrm.shape}")
        columns += [(name, nrm[:, k]) for k, name in enumerate(("nx", "ny", "nz"))]
    for name, values in (properties or {}).items():
        if not name.isidentifier() or name in {c[0] for c in columns}:
            raise ValueError(f"bad or repeated property name {name!r}")
        columns.append((name, _ply_column(name, values, n)))
    return columns


def _ply_column(name: str, values: npt.ArrayLike, n: int) -> npt.NDArray[np.generic]:
    arr = np.asarray(values)
    if arr.shape != (n,):
        raise ValueError(f"property {name!r} must have shape ({n},), got {arr.shape}")
    if arr.dtype == np.bool_:
        return arr.astype(np.uint8)
    if arr.dtype.kind in "iu" and arr.dtype.itemsize == 8:
        target = np.dtype(np.int32 if arr.dtype.kind == "i" else np.uint32)
        info = np.iinfo(target)
        if arr.size and (arr.min() < info.min or arr.max() > info.max):
            raise ValueError(f"property {name!r} does not fit a 32-bit PLY integer")
        return arr.astype(target)
    if arr.dtype.kind == "f" and arr.dtype.itemsize not in (4, 8):
        return arr.astype(np.float64)
    if arr.dtype.kind not in "iuf":
        raise ValueError(f"property {name!r} has a type PLY cannot hold: {arr.dtype}")
    return arr


def _code(dtype: np.dtype[np.generic]) -> str:
    return f"{dtype.kind}{dtype.itemsize}"


def _structured(columns: list[Column]) -> npt.NDArray[np.void]:
    dtype = np.dtype([(name, "<" + _code(col.dtype)) for name, col in columns])
    out = np.empty(columns[0][1].shape[0], dtype=dtype)
    for name, col in columns:
        out[name] = col
    return out


def _ply_data(
    vertex: npt.NDArray[np.void],
    faces: npt.NDArray[np.int32] | None,
    *,
    binary: bool,
    comments: tuple[str, ...],
) -> PlyData:
    """The file's elements as plyfile's PlyData (its header is the file's header)."""
    for comment in comments:
        if "\n" in comment or "\r" in comment:
            raise ValueError("a PLY comment cannot hold a newline")
    elements = [PlyElement.describe(vertex, "vertex")]
    if faces is not None:
        face = np.empty(faces.shape[0], dtype=[("vertex_indices", "<i4", (3,))])
        face["vertex_indices"] = faces
        elements.append(PlyElement.describe(face, "face", len_types={"vertex_indices": "u1"}))
    return PlyData(elements, text=not binary, byte_order="<",
                   comments=[UNITS_COMMENT, *comments])


def _write_ascii_vertices(f: IO[bytes], vertex: npt.NDArray[np.void]) -> None:
    if vertex.shape[0] == 0:
        return
    names = vertex.dtype.names or ()
    fmt = " ".join(_ASCII_FORMATS.get(_code(vertex.dtype[name]), "%d") for name in names)
    table = np.empty((vertex.shape[0], len(names)), dtype=object)
    for k, name in enumerate(names):
        table[:, k] = vertex[name].tolist()
    text = io.StringIO()
    np.savetxt(text, table, fmt=fmt)
    f.write(text.getvalue().encode("ascii"))


def _write(
    path: str | os.PathLike[str],
    vertex: npt.NDArray[np.void],
    faces: npt.NDArray[np.int32] | None,
    *,
    binary: bool,
    comments: tuple[str, ...],
) -> Path:
    ply = _ply_data(vertex, faces, binary=binary, comments=comments)

    def body(f: IO[bytes]) -> None:
        if binary and faces is None:
            ply.write(f)
            return
        f.write(ply.header.encode("ascii") + b"\n")
        if binary:
            f.write(vertex.tobytes())
        else:
            _write_ascii_vertices(f, vertex)
        if faces is None:
            return
        if binary:
            packed = np.empty(faces.shape[0], dtype=[("n", "u1"), ("vertex_indices", "<i4", (3,))])
            packed["n"] = 3
            packed["vertex_indices"] = faces
            f.write(packed.tobytes())
        elif faces.shape[0]:
            text = io.StringIO()
            np.savetxt(text, faces, fmt="3 %d %d %d")
            f.write(text.getvalue().encode("ascii"))

    return _atomic_write(Path(path), body)


def _atomic_write(path: Path, write: Callable[[IO[bytes]], None]) -> Path:
    """Write through ``write`` to a temporary file beside ``path``, then rename it over
    (:mod:`stripescan.atomic`)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic.open_atomic(path, "wb") as f:
        write(f)
    return path


# -- reading --------------------------------------------------------------------


def read_ply_points(
    path: str | os.PathLike[str],
) -> tuple[npt.NDArray[np.float64], dict[str, npt.NDArray[np.generic]]]:
    """Read the ``vertex`` element of a PLY file (any format plyfile reads).

    Args:
        path: the file.

    Returns:
        points (N, 3) float64 x, y, z, mm, and every other vertex property by name,
        each (N,) in the file's type (e.g. ``asw_px`` float32, ``frame`` int32).

    Raises:
        OSError: the file cannot be read.
        ValueError: not a PLY file, a truncated one, or one without x, y, z vertices.
    """
    vertex = _read(path)["vertex"].data
    names = vertex.dtype.names or ()
    if not {"x", "y", "z"} <= set(names):
        raise ValueError(f"{os.fspath(path)}: the vertex element has no x, y, z")
    points = np.stack([vertex["x"], vertex["y"], vertex["z"]], axis=1).astype(np.float64)
    props = {name: np.array(vertex[name]) for name in names if name not in ("x", "y", "z")}
    return points, props


def iter_ply_points(
    path: str | os.PathLike[str], *, rows: int = 100_000,
) -> Iterator[tuple[npt.NDArray[np.float64], dict[str, npt.NDArray[np.generic]]]]:
    """:func:`read_ply_points` in chunks of ``rows`` points (at least one chunk, maybe
    empty). A binary file is memory-mapped, so one chunk at a time is in memory; the
    file is opened (and its errors raised) at the first ``next``."""
    vertex = _read(path)["vertex"].data
    names = vertex.dtype.names or ()
    if not {"x", "y", "z"} <= set(names):
        raise ValueError(f"{os.fspath(path)}: the vertex element has no x, y, z")
    for start in range(0, max(len(vertex), 1), rows):
        part = vertex[start:start + rows]
        points = np.stack([part["x"], part["y"], part["z"]], axis=1).astype(np.float64)
        yield points, {n: np.array(part[n]) for n in names if n not in ("x", "y", "z")}


def read_ply_mesh(
    path: str | os.PathLike[str],
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int64]]:
    """Read a triangle mesh: its vertices and faces.

    Args:
        path: the file, with elements ``vertex`` (x, y, z) and ``face``
            (``vertex_indices``, three each); a file without faces has none.

    Returns:
        vertices (V, 3) float64, mm, and faces (F, 3) int64 vertex indices.

    Raises:
        OSError: the file cannot be read.
        ValueError: not a PLY file, a truncated one, a face that is not a triangle,
            or an index outside the vertices.
    """
    ply = _read(path, known_list_len={"face": {"vertex_indices": 3}})
    vertex = ply["vertex"].data
    if not {"x", "y", "z"} <= set(vertex.dtype.names or ()):
        raise ValueError(f"{os.fspath(path)}: the vertex element has no x, y, z")
    vertices = np.stack([vertex["x"], vertex["y"], vertex["z"]], axis=1).astype(np.float64)
    if "face" not in ply or ply["face"].count == 0:
        return vertices, np.zeros((0, 3), dtype=np.int64)
    raw = ply["face"].data["vertex_indices"]
    faces = (np.asarray(raw, dtype=np.int64) if raw.dtype != object
             else np.vstack(raw).astype(np.int64)).reshape(-1, 3)
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise ValueError(f"{os.fspath(path)}: faces index vertices outside 0..{len(vertices) - 1}")
    return vertices, faces


def _read(path: str | os.PathLike[str],
          known_list_len: Mapping[str, Mapping[str, int]] | None = None) -> PlyData:
    """plyfile's PlyData of a file; its parse errors become ValueError."""
    try:
        ply = PlyData.read(os.fspath(path), known_list_len=dict(known_list_len or {}))
    except PlyParseError as exc:
        raise ValueError(f"{os.fspath(path)}: not a readable PLY file: {exc}") from None
    if "vertex" not in ply:
        raise ValueError(f"{os.fspath(path)}: no vertex element")
    return ply


def vertex_count(path: str | os.PathLike[str]) -> int | None:
    """The vertex count a PLY file's header declares (what a reader reads), from its
    header alone; None when the file is missing or has no readable header."""
    try:
        with open(path, "rb") as f:
            head = f.read(64 * 1024)
    except OSError:
        return None
    end = head.find(b"end_header")
    if not head.startswith(b"ply") or end < 0:
        return None
    for line in head[:end].split(b"\n"):
        words = line.split()
        if len(words) == 3 and words[:2] == [b"element", b"vertex"] and words[2].isdigit():
            return int(words[2])
    return None


# -- growing a cloud in place -----------------------------------------------------

COUNT_WIDTH = 12
"""Characters of the appendable cloud's vertex count in its header (space-padded)."""


class PlyPointAppender:
    """A binary PLY point cloud that grows in place, a whole file after every flush.

    The header is written once, with the vertex count in a fixed-width field padded
    with spaces. :meth:`append` writes records past the last one; :meth:`flush`
    fsyncs them, and only then rewrites the count in place (and fsyncs again). So the
    file on disk parses at any moment, also after a kill -9 or a power cut: readers
    read the counted records and ignore whatever lies past them (an unflushed or torn
    tail, which the next append overwrites). Each flush costs only the new points.

    Args:
        path: the file to create (replaced: written beside and renamed over it).
        properties: per-point property names and numpy types, in file order, e.g.
            ``{"asw_px": np.float32, "frame": np.int32}`` (types as for
            :func:`write_ply_points`; int64 becomes int, bool uchar).
        points_dtype: float64 (double) or float32 (float) coordinates.
        comments: header comment lines after ``units mm`` (no newlines).
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        properties: Mapping[str, npt.DTypeLike] | None = None,
        *,
        points_dtype: npt.DTypeLike = np.float64,
        comments: tuple[str, ...] = (),
    ) -> None:
        self.path = Path(path)
        self._dtype = _appender_dtype(properties or {}, np.dtype(points_dtype))
        header = _ply_data(np.empty(0, dtype=self._dtype), None, binary=True,
                           comments=comments).header
        count_line = "element vertex 0"
        at = header.index(count_line) + len("element vertex ")
        header = header.replace(count_line, "element vertex " + self._field(0), 1)
        blob = (header + "\n").encode("ascii")
        self._count_offset = len(header[:at].encode("ascii"))
        self._data_offset = len(blob)
        _atomic_write(self.path, lambda f: _write_all(f, blob))
        self._fd: int | None = os.open(self.path, os.O_RDWR)
        self._written = 0
        self._count = 0

    @property
    def count(self) -> int:
        """Points on disk as far as a reader sees them (flushed)."""
        return self._count

    @property
    def appended(self) -> int:
        """Points appended so far, flushed or not."""
        return self._written

    def append(self, points: npt.ArrayLike,
               properties: Mapping[str, npt.ArrayLike] | None = None) -> None:
        """Append points after the last ones (not yet durable: see :meth:`flush`).

        Args:
            points: (N, 3) coordinates, mm.
            properties: each declared property's values, (N,) each.

        Raises:
            ValueError: wrong shapes, missing or unknown properties, values that do
                not fit the declared type (nothing is written), or a closed appender.
        """
        fd = self._need_open()
        columns = _vertex_columns(points, None, properties)
        names = [name for name, _ in columns]
        if names != list(self._dtype.names or ()):
            raise ValueError(f"properties must be {list(self._dtype.names or ())[3:]} in this "
                             f"order, got {names[3:]}")
        records = np.empty(columns[0][1].shape[0], dtype=self._dtype)
        for name, col in columns:
            records[name] = _fitted(name, col, self._dtype[name])
        offset = self._data_offset + self._written * self._dtype.itemsize
        data = records.tobytes()
        while data:
            done = os.pwrite(fd, data, offset)
            data, offset = data[done:], offset + done
        self._written += records.shape[0]

    def flush(self) -> None:
        """Make the appended points durable, then count them in the header."""
        fd = self._need_open()
        if self._written == self._count:
            return
        os.fsync(fd)
        os.pwrite(fd, self._field(self._written).encode("ascii"), self._count_offset)
        os.fsync(fd)
        self._count = self._written

    def close(self) -> None:
        """Flush and close the file (idempotent)."""
        if self._fd is None:
            return
        try:
            self.flush()
        finally:
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> PlyPointAppender:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _need_open(self) -> int:
        if self._fd is None:
            raise ValueError(f"{self.path}: the appender is closed")
        return self._fd

    @staticmethod
    def _field(count: int) -> str:
        text = str(count)
        if len(text) > COUNT_WIDTH:
            raise ValueError(f"a cloud of {count} points does not fit the header's count")
        return text.ljust(COUNT_WIDTH)


def _appender_dtype(properties: Mapping[str, npt.DTypeLike],
                    points_dtype: np.dtype[np.generic]) -> np.dtype[np.void]:
    if points_dtype not in (np.dtype(np.float64), np.dtype(np.float32)):
        raise ValueError(f"points_dtype must be float64 or float32, got {points_dtype}")
    fields = [(c, "<" + _code(points_dtype)) for c in "xyz"]
    for name, dtype in properties.items():
        if not name.isidentifier() or name in {f[0] for f in fields}:
            raise ValueError(f"bad or repeated property name {name!r}")
        stored = _ply_column(name, np.zeros(1, dtype=np.dtype(dtype)), 1).dtype
        fields.append((name, "<" + _code(stored)))
    return np.dtype(fields)


def _write_all(f: IO[bytes], data: bytes) -> None:
    f.write(data)


def _fitted(name: str, values: npt.NDArray[np.generic],
            target: np.dtype[Any]) -> npt.NDArray[np.generic]:
    """Values cast to a declared type; ValueError when they would change."""
    if target.kind in "iu":
        if values.dtype.kind not in "iu":
            raise ValueError(f"property {name!r} must be integers ({target}), got {values.dtype}")
        info = np.iinfo(target)
        if values.size and (values.min() < info.min or values.max() > info.max):
            raise ValueError(f"property {name!r} does not fit its type {target}")
    return values.astype(target, copy=False)
