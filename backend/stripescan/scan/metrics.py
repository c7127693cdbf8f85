"""Run metrics: the paper's R_eff (eq. 14) and R_in (eq. 15), and what the paper
could not measure without ground truth: point errors, coverage and holes."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from stripescan.geometry.surface import Surface, coverage, holes
from stripescan.parts.manifest import Part
from stripescan.scan.records import FrameRecord


def r_eff(n_eff_points: int, columns: int, n_valid_frames: int) -> float:
    """Ratio of effective points, eq. 14: N_eff / (V_c * N_val), as a fraction 0..1."""
    if columns <= 0 or n_valid_frames <= 0:
        return 0.0
    return n_eff_points / (columns * n_valid_frames)


def r_in(n_invalid_frames: int, n_total_frames: int) -> float:
    """Ratio of invalid frames, eq. 15: N_inval / N_total, as a fraction 0..1."""
    return n_invalid_frames / n_total_frames if n_total_frames > 0 else 0.0


def truth_errors(points: npt.NDArray[np.float64], part: Part) -> npt.NDArray[np.float64]:
    """Height error of each point against the part's true surface, mm (|z - h(x, y)|);
    NaN for points off the part."""
    if points.size == 0:
        return np.zeros(0)
    return np.abs(points[:, 2] - part.height(points[:, 0], points[:, 1]))


def profile_spacing(records: Sequence[FrameRecord]) -> dict[str, float]:
    """Spacing of consecutive valid profiles along the scan, mm."""
    ys = np.array([r.stage_mm for r in records if r.valid and r.points > 0])
    if ys.size < 2:
        return {"spacing_mean_mm": float("nan"), "spacing_max_mm": float("nan")}
    d = np.diff(ys)
    return {"spacing_mean_mm": float(d.mean()), "spacing_max_mm": float(d.max()),
            "spacing_p95_mm": float(np.percentile(d, 95))}


def run_metrics(records: Sequence[FrameRecord], points: npt.NDArray[np.float64], part: Part, *,
                columns: int, surface: Surface | None, scan_range_mm: tuple[float, float],
                band_px: tuple[float, float], smooth: tuple[float, float] | None = None,
                cell_mm: float = 0.5) -> dict[str, Any]:
    """All metrics of one run (ratios as fractions 0..1, lengths in mm)."""
    n_total = len(records)
    n_valid = sum(1 for r in records if r.valid)
    in_band = sum(1 for r in records if r.in_band)
    n_eff = int(sum(r.points for r in records))
    errors = truth_errors(points, part)
    finite = errors[np.isfinite(errors)]
    asws = np.array([r.asw_px for r in records if r.asw_px is not None], dtype=np.float64)
    out: dict[str, Any] = {
        "frames": n_total,
        "valid_frames": n_valid,
        "invalid_frames": n_total - n_valid,
        "points": int(points.shape[0]),
        "R_eff": r_eff(n_eff, columns, n_valid),
        "R_in": r_in(n_total - in_band, n_total),
        "in_band_fraction": in_band / n_total if n_total else 0.0,
        "asw_mean_px": float(asws.mean()) if asws.size else None,
        "asw_std_px": float(asws.std()) if asws.size else None,
        "band_px": list(band_px),
        "truth_rmse_mm": float(np.sqrt(np.mean(finite**2))) if finite.size else None,
        "truth_p95_mm": float(np.percentile(finite, 95)) if finite.size else None,
        "truth_max_mm": float(finite.max()) if finite.size else None,
        "off_part_points": int(errors.size - finite.size),
    }
    out.update(profile_spacing(records))
    if smooth is not None:
        out["avr_px"], out["rmse_px"] = smooth
    if surface is not None:
        x_range = (-part.size_mm[0] / 2, part.size_mm[0] / 2)
        out["mesh_vertices"] = int(surface.vertices.shape[0])
        out["mesh_faces"] = int(surface.faces.shape[0])
        # Coverage over the part's footprint inside the scanned range.
        out["coverage"] = coverage(surface, x_range, scan_range_mm, cell_mm)
        out["holes"] = holes(surface, x_range, scan_range_mm, cell_mm)
    return out
