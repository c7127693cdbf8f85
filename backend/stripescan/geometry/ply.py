"""PLY export of clouds and meshes: binary little-endian (default) or ASCII.

Written with numpy structured arrays, so a million points take a fraction of a
second. Every file is written atomically: to a temporary file beside the target,
flushed and fsynced, then renamed over it; a reader never sees half a file.

Property types follow the numpy dtype: float64 -> double, float32 -> float,
int8/16/32 and uint8/16/32 -> char/short/int and uchar/ushort/uint, bool -> uchar.
PLY has no 64-bit integer, so int64 and uint64 are written as int and uint when
their values fit (ValueError otherwise).
"""

from __future__ import annotations

import io
import os
import tempfile
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import IO, Any

import numpy as np
import numpy.typing as npt

_PLY_TYPES: dict[str, str] = {
    "f8": "double", "f4": "float",
    "i1": "char", "i2": "short", "i4": "int",
    "u1": "uchar", "u2": "ushort", "u4": "uint",
}
_ASCII_FORMATS: dict[str, str] = {"f8": "%.17g", "f4": "%.9g"}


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
    columns = _vertex_columns(points, None, properties)
    return _write(path, [("vertex", columns)], binary=binary, comments=comments)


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
    face = np.empty(tri.shape[0], dtype=[("n", "u1"), ("vertex_indices", "<i4", (3,))])
    face["n"] = 3
    face["vertex_indices"] = tri
    return _write(
        path, [("vertex", columns), ("face", face)], binary=binary, comments=comments
    )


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


def _header(
    elements: list[tuple[str, list[Column] | npt.NDArray[np.void]]],
    *,
    binary: bool,
    comments: tuple[str, ...],
) -> bytes:
    lines = ["ply", "format " + ("binary_little_endian" if binary else "ascii") + " 1.0"]
    for comment in comments:
        if "\n" in comment or "\r" in comment:
            raise ValueError("a PLY comment cannot hold a newline")
        lines.append(f"comment {comment}")
    for name, body in elements:
        if isinstance(body, list):
            lines.append(f"element {name} {body[0][1].shape[0]}")
            lines += [f"property {_PLY_TYPES[_code(col.dtype)]} {prop}" for prop, col in body]
        else:
            lines.append(f"element {name} {body.shape[0]}")
            lines.append("property list uchar int vertex_indices")
    lines.append("end_header")
    return ("\n".join(lines) + "\n").encode("ascii")


def _write_ascii_columns(f: IO[bytes], columns: list[Column]) -> None:
    n = columns[0][1].shape[0]
    if n == 0:
        return
    fmt = " ".join(_ASCII_FORMATS.get(_code(col.dtype), "%d") for _, col in columns)
    table = np.empty((n, len(columns)), dtype=object)
    for k, (_, col) in enumerate(columns):
        table[:, k] = col.tolist()
    text = io.StringIO()
    np.savetxt(text, table, fmt=fmt)
    f.write(text.getvalue().encode("ascii"))


def _write(
    path: str | os.PathLike[str],
    elements: list[tuple[str, list[Column] | npt.NDArray[np.void]]],
    *,
    binary: bool,
    comments: tuple[str, ...],
) -> Path:
    header = _header(elements, binary=binary, comments=comments)

    def body(f: IO[bytes]) -> None:
        f.write(header)
        for _, data in elements:
            if isinstance(data, list):
                if binary:
                    f.write(_structured(data).tobytes())
                else:
                    _write_ascii_columns(f, data)
            elif binary:
                f.write(data.tobytes())
            elif data.shape[0]:
                text = io.StringIO()
                np.savetxt(text, data["vertex_indices"], fmt="3 %d %d %d")
                f.write(text.getvalue().encode("ascii"))

    return _atomic_write(Path(path), body)


def _atomic_write(path: Path, write: Callable[[IO[bytes]], None]) -> Path:
    """Write through ``write`` to a temporary file beside ``path``, then rename it over."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            os.fchmod(f.fileno(), 0o644)  # mkstemp's 0600 would stick to the target
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    try:  # make the rename itself durable
        dir_fd = os.open(path.parent, os.O_RDONLY)
    except OSError:
        return path
    try:
        os.fsync(dir_fd)
    except OSError:
        pass
    finally:
        os.close(dir_fd)
    return path


def read_ply_points(path: Path | str) -> tuple[npt.NDArray[np.float64], dict[str, npt.NDArray[Any]]]:
    """Points (N, 3) float64 and their other vertex properties, by name, of a PLY file."""
    from plyfile import PlyData

    v = PlyData.read(str(path))["vertex"].data
    points = np.stack([v["x"], v["y"], v["z"]], axis=1).astype(np.float64)
    names = v.dtype.names or ()
    return points, {n: np.asarray(v[n]) for n in names if n not in ("x", "y", "z")}


def read_ply_mesh(path: Path | str) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int64]]:
    """Vertices (V, 3) float64 and triangle faces (F, 3) int64 of a PLY mesh."""
    from plyfile import PlyData

    ply = PlyData.read(str(path))
    v = ply["vertex"]
    vertices = np.stack([v["x"], v["y"], v["z"]], axis=1).astype(np.float64)
    indices = ply["face"]["vertex_indices"]
    faces = (np.vstack(indices).astype(np.int64) if len(indices)
             else np.zeros((0, 3), dtype=np.int64))
    return vertices, faces
