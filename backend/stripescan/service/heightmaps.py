"""A run's height map as a file: a 32-bit float TIFF (NaN where no point fell) or a CSV
grid (docs/measure.md), the same grid as GET /api/scans/{id}/heightmap: made from the
map the workstation keeps (:class:`~stripescan.service.heavy.HeightMaps`), so a run's
JSON map, TIFF and CSV of one cell cost one height map."""

from __future__ import annotations

import io
from typing import TYPE_CHECKING, Literal

import cv2
import numpy as np

from stripescan.schemas.profiler import HeightMapPublic

if TYPE_CHECKING:
    from stripescan.service.heavy import HeightMaps
    from stripescan.service.manager import ScanManager

GridFormat = Literal["tiff", "csv"]


def heightmap_file(maps: HeightMaps, manager: ScanManager, run_id: str, fmt: GridFormat,
                   cell_mm: float | None) -> bytes:
    """The run's height map (mm): TIFF rows along y from y0 (row 0 first), or CSV with
    a ``#`` line (x0, y0, cell), a header of the cells' x centres and a row per y
    centre (empty cells empty)."""
    m = HeightMapPublic.model_validate_json(maps.json(manager, run_id, cell_mm))
    z = np.array([[np.nan if v is None else v for v in row] for row in m.z_mm],
                 dtype=np.float32).reshape(m.ny, m.nx)
    if fmt == "tiff":
        ok, buf = cv2.imencode(".tiff", z)
        if not ok:  # pragma: no cover - OpenCV writes float TIFF
            raise RuntimeError("OpenCV could not write the TIFF")
        return bytes(buf)
    xc = m.x0_mm + (np.arange(m.nx) + 0.5) * m.cell_mm
    yc = m.y0_mm + (np.arange(m.ny) + 0.5) * m.cell_mm
    out = io.StringIO()
    out.write(f"# stripescan height map of run {run_id}; z_mm, mm; x0_mm {m.x0_mm:.6f}, "
              f"y0_mm {m.y0_mm:.6f}, cell_mm {m.cell_mm:.6f}; columns x_mm, rows y_mm\n")
    out.write("y_mm\\x_mm," + ",".join(f"{x:.4f}" for x in xc) + "\n")
    for i, y in enumerate(yc):
        cells = ("" if not np.isfinite(v) else f"{v:.6f}" for v in z[i].astype(np.float64))
        out.write(f"{y:.4f}," + ",".join(cells) + "\n")
    return out.getvalue().encode()
