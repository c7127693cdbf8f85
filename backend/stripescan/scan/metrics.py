"""Run metrics: the paper's R_eff (eq. 14) and R_in (eq. 15), what a run cost (frames,
points per frame, scan time at the camera's rate), and what the paper could not
measure without ground truth: point errors, coverage and holes.

Truth errors are normal distances to the part's true surface z = h(x, y): for a
point p, ``d = (z - h(x, y)) / sqrt(1 + |grad h(x, y)|^2)``, the vertical offset
times the z component of the unit normal (:meth:`stripescan.parts.Part.normal`,
central differences). It is exact on a plane and first order on a curved surface
(off by about ``d^2 |grad h|^2 / (2 R)`` for a radius of curvature R: 0.2 um for a
50 um error at a 60 degree slope of a 20 mm sphere, 0.4 %; tests/scan/test_baselines.py
checks both). Signed: positive above the surface.
``truth_rmse_mm``, ``truth_bias_mm`` (mean d), ``truth_std_mm`` (its scatter),
``truth_p95_mm`` and ``truth_max_mm`` (of |d|) are of d; the vertical RMSE of
|z - h| is kept as ``truth_vertical_rmse_mm``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from stripescan.geometry.surface import Surface, coverage, holes
from stripescan.parts.manifest import Part
from stripescan.recording.records import FrameRecord


def r_eff(n_eff_points: int, columns: int, n_used_frames: int) -> float:
    """Ratio of effective points, eq. 14: N_eff / (V_c * N_val), as a fraction 0..1.

    N_val is the paper's "number of effective stripe images", the images whose
    centres were computed: the used frames (``FrameRecord.used``; in an adaptive run
    under an ASW controller these are its valid frames, in a fixed run every frame
    with centres, so that R_eff stays a share of the columns).
    """
    if columns <= 0 or n_used_frames <= 0:
        return 0.0
    return n_eff_points / (columns * n_used_frames)


def r_in(n_invalid_frames: int, n_total_frames: int) -> float:
    """Ratio of invalid frames, eq. 15: N_inval / N_total, as a fraction 0..1."""
    return n_invalid_frames / n_total_frames if n_total_frames > 0 else 0.0


def truth_errors(points: npt.NDArray[np.float64], part: Part) -> npt.NDArray[np.float64]:
    """Vertical error of each (N, 3) point against the part's true surface, (N,) mm
    (|z - h(x, y)|); NaN for points off the part."""
    if points.size == 0:
        return np.zeros(0)
    return np.abs(points[:, 2] - part.height(points[:, 0], points[:, 1]))


def truth_normal_errors(points: npt.NDArray[np.float64], part: Part) -> npt.NDArray[np.float64]:
    """Signed normal distance of each (N, 3) point to the part's true surface, (N,) mm
    (module doc: positive above it); NaN for points off the part."""
    if points.size == 0:
        return np.zeros(0)
    x, y = points[:, 0], points[:, 1]
    dz = points[:, 2] - part.height(x, y)
    return dz * part.normal(x, y)[:, 2]


def error_summary(errors_mm: npt.NDArray[np.float64]) -> dict[str, float | None]:
    """RMSE, bias (mean), scatter (std), 95th percentile and max of |d| of the finite
    signed (N,) errors, mm (None for each without any)."""
    d = errors_mm[np.isfinite(errors_mm)]
    if not d.size:
        return {k: None for k in ("truth_rmse_mm", "truth_bias_mm", "truth_std_mm",
                                  "truth_p95_mm", "truth_max_mm")}
    a = np.abs(d)
    return {"truth_rmse_mm": float(np.sqrt(np.mean(d**2))), "truth_bias_mm": float(d.mean()),
            "truth_std_mm": float(d.std()), "truth_p95_mm": float(np.percentile(a, 95)),
            "truth_max_mm": float(a.max())}


def scan_time_s(exposures_ms: Sequence[float], stages_mm: Sequence[float], *,
                frame_rate_hz: float, stage_speed_mm_s: float | None = None) -> float:
    """How long the frames take on the rig's clock, s.

    Each frame takes the longest of the camera's frame period, its exposure and the
    stage travel from the previous frame's position at ``stage_speed_mm_s`` (None:
    no travel time): the rule of the simulated rig's clock (``sim.rig``).
    """
    t = np.asarray(exposures_ms, dtype=np.float64) * 1e-3
    if not t.size:
        return 0.0
    y = np.asarray(stages_mm, dtype=np.float64)
    travel = np.abs(np.diff(y, prepend=y[0]))
    move = travel / stage_speed_mm_s if stage_speed_mm_s else np.zeros_like(t)
    return float(np.sum(np.maximum(np.maximum(1.0 / frame_rate_hz, t), move)))


def profile_spacing(records: Sequence[FrameRecord]) -> dict[str, float]:
    """Spacing of consecutive profiles that gave points along the scan, mm."""
    ys = np.array([r.stage_mm for r in records if r.used and r.points > 0])
    if ys.size < 2:
        return {"spacing_mean_mm": float("nan"), "spacing_max_mm": float("nan")}
    d = np.diff(ys)
    return {"spacing_mean_mm": float(d.mean()), "spacing_max_mm": float(d.max()),
            "spacing_p95_mm": float(np.percentile(d, 95))}


def used_profiles(records: Sequence[FrameRecord], frames_per_profile: int = 1) -> int:
    """Profiles that gave points: groups of ``frames_per_profile`` consecutive records
    with at least one used frame (used frames when 1)."""
    n = max(int(frames_per_profile), 1)
    used = [r.used for r in records]
    return sum(1 for i in range(0, len(used), n) if any(used[i:i + n]))


def run_metrics(records: Sequence[FrameRecord], points: npt.NDArray[np.float64], part: Part, *,
                columns: int, surface: Surface | None, scan_range_mm: tuple[float, float],
                band_px: tuple[float, float], smooth: tuple[float, float] | None = None,
                cell_mm: float = 0.5, frames_per_profile: int = 1,
                scan_time: float | None = None,
                truth: Callable[[npt.NDArray[np.float64]], npt.NDArray[np.float64]] | None = None,
                ) -> dict[str, Any]:
    """All metrics of one run (ratios as fractions 0..1, lengths in mm, times in s).

    One meaning of valid in every mode: a frame is valid when its ASW is in the band
    (``FrameRecord.valid``); ``invalid_frames`` are the others and R_in (eq. 15) is
    their share. R_eff's N_val counts the profiles whose centres became points
    (:func:`used_profiles`): the used frames of a single-exposure run, the profiles
    of a multi-exposure run; ``points_per_frame``
    divides by every frame captured. ``scan_time``: the run's :func:`scan_time_s`.
    ``truth``: the signed normal errors of points against a true surface that is not the
    part's height field (a turntable run's object frame); then the errors are its, the
    vertical RMSE is None, and the coverage of the scan plane is left to the caller.
    """
    n_total = len(records)
    n_valid = sum(1 for r in records if r.valid)
    n_eff = int(sum(r.points for r in records))
    signed = truth(points) if truth is not None else truth_normal_errors(points, part)
    errors = np.abs(signed) if truth is not None else truth_errors(points, part)
    finite = errors[np.isfinite(errors)]
    asws = np.array([r.asw_px for r in records if r.asw_px is not None], dtype=np.float64)
    out: dict[str, Any] = {
        "frames": n_total,
        "valid_frames": n_valid,
        "invalid_frames": n_total - n_valid,
        "used_frames": sum(1 for r in records if r.used),
        "points": int(points.shape[0]),
        "frames_per_profile": max(int(frames_per_profile), 1),
        "points_per_frame": n_eff / n_total if n_total else 0.0,
        "scan_time_s": scan_time,
        "R_eff": r_eff(n_eff, columns, used_profiles(records, frames_per_profile)),
        "R_in": r_in(n_total - n_valid, n_total),
        "in_band_fraction": n_valid / n_total if n_total else 0.0,
        "asw_mean_px": float(asws.mean()) if asws.size else None,
        "asw_std_px": float(asws.std()) if asws.size else None,
        "band_px": list(band_px),
        **error_summary(signed),
        "truth_vertical_rmse_mm": (float(np.sqrt(np.mean(finite**2)))
                                   if finite.size and truth is None else None),
        "off_part_points": int(errors.size - finite.size),
    }
    out.update(profile_spacing(records))
    if smooth is not None:
        out["avr_px"], out["rmse_px"] = smooth
    if surface is not None:
        out["mesh_vertices"] = int(surface.vertices.shape[0])
        out["mesh_faces"] = int(surface.faces.shape[0])
    if surface is not None and truth is None:
        x_range = (-part.size_mm[0] / 2, part.size_mm[0] / 2)
        # Coverage over the part's footprint inside the scanned range.
        out["coverage"] = coverage(surface, x_range, scan_range_mm, cell_mm)
        out["holes"] = holes(surface, x_range, scan_range_mm, cell_mm)
    return out
