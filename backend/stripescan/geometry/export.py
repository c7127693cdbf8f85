"""Exports besides PLY: a mesh as binary STL, a point cloud as CSV, both in mm.

STL has no field for units, so its 80-byte header says them; the CSV names them in
its column names (``x_mm``) and in a ``#`` comment line before the header row.
Coordinates are the part frame of the run (docs/architecture.md, "Calibration").
"""

from __future__ import annotations

import io
from collections.abc import Iterable, Iterator, Mapping
from typing import Any

import numpy as np
import numpy.typing as npt

STL_HEADER = b"stripescan mesh; units mm; part frame (x across, y along the scan, z up)"
_STL_FACET = np.dtype([("normal", "<f4", (3,)), ("v", "<f4", (3, 3)), ("attr", "<u2")])

CSV_UNITS = {"asw_px": "px", "exposure_ms": "ms", "intensity": "DN (0-255)",
             "frame": "frame index", "column": "camera column"}
"""Units of the point properties a cloud.ply carries (scan.outputs.CLOUD_PROPERTIES)."""


STL_FACES_PER_CHUNK = 32_768
"""Facets made at once by :func:`stl_chunks` (1.6 MB of STL, about 5 MB of work)."""


def stl_chunks(vertices: npt.ArrayLike, faces: npt.ArrayLike, *,
               faces_per_chunk: int = STL_FACES_PER_CHUNK) -> Iterator[bytes]:
    """A triangle mesh as binary STL (float32 coordinates, mm), in chunks.

    Args:
        vertices: (V, 3) mm.
        faces: (F, 3) vertex indices.
        faces_per_chunk: facets per chunk after the first (header and count).

    Returns:
        The file's bytes in order: the 80-byte header (:data:`STL_HEADER`) with the
        facet count, then per facet its unit normal (right-handed from the vertex order;
        zero for a degenerate triangle), three vertices and a zero attribute. The
        shapes and indices are checked before the first chunk.

    Raises:
        ValueError: wrong shapes or an index outside the vertices.
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces)
    if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3:
        raise ValueError(f"need (V, 3) vertices and (F, 3) faces, got {v.shape} and {f.shape}")
    if f.size and (f.min() < 0 or f.max() >= len(v)):
        raise ValueError("a face names a vertex that does not exist")
    return _stl_chunks(v, f, faces_per_chunk)


def _stl_chunks(v: npt.NDArray[np.float64], f: npt.NDArray[Any],
                faces_per_chunk: int) -> Iterator[bytes]:
    yield STL_HEADER.ljust(80, b" ")[:80] + np.uint32(len(f)).tobytes()
    for lo in range(0, len(f), faces_per_chunk):
        tri = v[f[lo:lo + faces_per_chunk]]  # (n, 3, 3)
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        length = np.linalg.norm(n, axis=1, keepdims=True)
        n = np.divide(n, length, out=np.zeros_like(n), where=length > 0)
        facets = np.zeros(len(tri), dtype=_STL_FACET)
        facets["normal"], facets["v"] = n, tri
        yield facets.tobytes()


def stl_bytes(vertices: npt.ArrayLike, faces: npt.ArrayLike) -> bytes:
    """The whole binary STL of :func:`stl_chunks` at once (small meshes)."""
    return b"".join(stl_chunks(vertices, faces))


def points_csv(points: npt.ArrayLike, properties: Mapping[str, npt.ArrayLike] | None = None,
               *, rows_per_chunk: int = 100_000) -> Iterator[str]:
    """A point cloud as CSV text, in chunks: a ``#`` line with the units, a header
    row, then a row a point (x, y, z to the micrometre, then the properties).

    Args:
        points: (N, 3) mm, part frame.
        properties: per-point (N,) values, written after x, y, z in the given order.
        rows_per_chunk: points per yielded chunk (the first chunk has the header too).

    Raises:
        ValueError: wrong shapes (before anything is yielded).
    """
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"need (N, 3) points, got {p.shape}")
    props = {k: np.asarray(a) for k, a in (properties or {}).items()}
    for name, values in props.items():
        if values.shape != (len(p),):
            raise ValueError(f"property {name!r} has shape {values.shape}, need ({len(p)},)")
    return _csv_chunks(p, props, rows_per_chunk)


def chunked_points_csv(chunks: Iterable[tuple[npt.ArrayLike, Mapping[str, npt.ArrayLike]]],
                       ) -> Iterator[str]:
    """:func:`points_csv` of a cloud given in chunks (``geometry.ply.iter_ply_points``),
    one chunk in memory at a time: the header once, then each chunk's rows."""
    for i, (points, properties) in enumerate(chunks):
        texts = points_csv(points, properties, rows_per_chunk=max(len(points), 1))  # type: ignore[arg-type]
        head = next(texts)
        if i == 0:
            yield head
        yield from texts


def _csv_chunks(p: npt.NDArray[np.float64], props: dict[str, npt.NDArray[Any]],
                rows_per_chunk: int) -> Iterator[str]:
    units = ", ".join(f"{k} in {CSV_UNITS.get(k, 'its own unit')}" for k in props)
    head = ("# stripescan point cloud; x_mm, y_mm, z_mm in mm, part frame"
            + (f"; {units}" if units else "") + "\n"
            + ",".join(["x_mm", "y_mm", "z_mm", *props]) + "\n")
    fmt = ["%.6f"] * 3 + ["%d" if a.dtype.kind in "iub" else "%.7g" for a in props.values()]
    table = np.column_stack([p, *(a.astype(np.float64) for a in props.values())])
    yield head
    for start in range(0, len(table), rows_per_chunk):
        out = io.StringIO()
        np.savetxt(out, table[start:start + rows_per_chunk], fmt=fmt, delimiter=",")
        yield out.getvalue()
