"""Calibration error: simulated calibrations against the truth, and what they cost a scan.

For each calibration seed, renders a calibration set (12 board views, 6 laser
on/off pairs), calibrates it (``stripescan.calibrate.simulated``) and compares with
the simulator's truth; then scans each of the four sample parts adaptively (the
paper's linear iteration, starting at sqrt(Ta Tb), scan seed 0) once with the true
calibration and once per measured one: the frames are the same, only the
triangulation differs. Writes the section "Calibration error" of docs/results.md
(replacing it when it is there, the rest of the file untouched).

Run: ``.venv/bin/python examples/calibration_error.py [--seeds 5] [--step-mm 1.0] [--out docs]``
(about 3 to 5 minutes on a 2-core machine).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from stripescan.calibrate.simulated import CalibrationErrors, simulated_calibration
from stripescan.devices import simulated_rig, with_calibration
from stripescan.scan import ScanConfig, find_ta_tb, run_scan

PARTS = ["aluminum_stamped", "mickey_mouse", "brown_convex", "pink_concave"]
HEADING = "## Calibration error"

# (field, label, scale to the shown unit, the bound or "")
QUANTITIES = (
    ("fx_pct", "fx error (%)", 1.0, "0.5"),
    ("fy_pct", "fy error (%)", 1.0, "0.5"),
    ("cx_px", "cx error (px)", 1.0, "2"),
    ("cy_px", "cy error (px)", 1.0, "2"),
    ("normal_deg", "laser plane normal (deg)", 1.0, "0.1"),
    ("offset_centre_mm", "plane offset d at the camera centre (µm)", 1000.0, "50"),
    ("offset_points_mm", "plane offset at the laser points, mean (µm)", 1000.0, "(50)"),
    ("offset_field_max_mm", "plane offset over the field at 0-20 mm, max (µm)", 1000.0, "(50)"),
    ("scan_dir_deg", "scan direction (deg)", 1.0, "0.1"),
    ("centre_mm", "camera centre in the sensor frame (µm)", 1000.0, ""),
    ("rotation_deg", "sensor frame rotation (deg)", 1.0, ""),
    ("field_rms_mm", "triangulated point, RMS over the field (µm)", 1000.0, ""),
    ("field_x_mean_mm", "  its mean x_s shift (µm)", 1000.0, ""),
    ("field_z_mean_mm", "  its mean height shift (µm)", 1000.0, ""),
    ("rms_px", "reprojection RMS (px)", 1.0, ""),
    ("plane_sigma_mm", "laser plane sigma (µm)", 1000.0, ""),
)


READING = """Reading the numbers. The intrinsics, the normal, d and the scan direction are
well inside the issue's bounds. Two numbers are not:

- The plane offset where the laser points are (and over the field) is about 0.1 mm,
  twice the issue's 0.05 mm, although d at the camera centre is within it. Both
  planes are compared in the camera frame, and the measured camera frame is turned
  by the principal point's error: cy is 0.9 to 1.7 px high (1.2 to 1.7 in the run above) on every seed (OpenCV's
  own standard deviation of cy is 0.85 px; the corners themselves are found within
  0.03 px RMS and without bias, and with the true corners the calibration is exact),
  i.e. 0.016 to 0.031 deg, which 300 mm from the camera is 0.08 to 0.16 mm. The
  stage top is measured in the same turned frame, so it cancels in the sensor frame:
  a pixel triangulates within 8 to 30 µm of the truth. Fitting radial distortion
  only (k1, k2: no tangential terms and no k3; the simulated lens has none) halves cy's
  error and brings the offset at the points to 18 to 28 µm (seeds 0-2, measured by
  hand), but does not change what a scan sees (the same x and height shifts), so the
  routine keeps the full model a real lens needs.
- The truth RMSE with the measured calibration is more than 20 % above the true
  calibration's on the parts with steep flanks. What a scan sees is a rigid shift of
  every point: 7 to 28 µm along the laser line (x_s) and 2 to 9 µm down. The
  sensor frame's x origin is defined by the camera centre, 268 mm above the stage:
  a tilt of the measured stage top (a single reference view, the board flat on the
  stage) by 0.005 deg moves it by 23 µm; the height shift is the reference board's
  depth error (0.002 % of its 300 mm). The truth RMSE measures the height error at
  the true (x, y), so a lateral shift of s on a flank of slope g adds g s: the most
  on Mickey's steep head, the least on the gentle pink bowl. Taking the two mean
  shifts off the measured cloud (measured by hand, Mickey, seed 4, on renders with
  the earlier per-pixel speckle) brought its truth RMSE from 26.0 to 8.5 µm against
  the true calibration's 8.2 µm: the shift is the whole miss. Both shifts are far below what the chessboard and its 0.03 px corners
  can pin down with 18 views (the sensor frame's rotation is 0.01 to 0.035 deg); the
  20 % bound on parts
whose scan is 8 µm RMSE asks for a sensor frame good to about 5 µm over a 90 mm field."""


def error_table(errors: list[CalibrationErrors]) -> str:
    """Markdown: one row per quantity, a column per seed, the mean and worst of |error|."""
    seeds = " | ".join(f"seed {e.seed}" for e in errors)
    lines = [f"| quantity | {seeds} | mean abs | worst abs | issue bound |",
             "| --- |" + " --- |" * (len(errors) + 3)]
    for key, label, scale, bound in QUANTITIES:
        values = np.array([float(getattr(e, key)) * scale for e in errors])
        cells = " | ".join(f"{v:+.4g}" for v in values)
        lines.append(f"| {label} | {cells} | {np.abs(values).mean():.4g} | "
                     f"{np.abs(values).max():.4g} | {bound} |")
    return "\n".join(lines)


def scan_rows(errors: list[CalibrationErrors], calibrations: list, step_mm: float) -> list[str]:
    """Markdown rows: per part, truth RMSE (µm) with the true and each measured calibration."""
    rows = []
    for part in PARTS:
        ta, tb = find_ta_tb(part, seed=0)
        cfg = ScanConfig(part=part, mode="adaptive", controller="linear",
                         exposure_ms=float(np.sqrt(ta * tb)), step_mm=step_mm, seed=0)
        true_rmse = run_scan(cfg).metrics["truth_rmse_mm"]
        measured = [run_scan(cfg, rig_factory=with_calibration(simulated_rig, cal)).metrics[
            "truth_rmse_mm"] for cal in calibrations]
        ratios = np.array(measured) / true_rmse
        cells = " | ".join(f"{1000 * m:.1f}" for m in measured)
        rows.append(f"| {part} | {1000 * true_rmse:.1f} | {cells} | {ratios.mean():.2f} | "
                    f"{ratios.max():.2f} |")
        print(rows[-1], flush=True)
    return rows


def section(errors: list[CalibrationErrors], scans: list[str], step_mm: float) -> str:
    seeds = " | ".join(f"seed {e.seed}" for e in errors)
    return f"""{HEADING}

Written by `examples/calibration_error.py` (acceptance 1 of issue 12). Each seed
renders a calibration set of 12 board views and 6 laser on/off pairs (3 placements
x 2 stage positions, `stripescan.sim.target`), calibrates it
(`stripescan.calibrate.run_calibration`, the full 5-coefficient distortion model)
and compares with the simulator's truth (`stripescan.calibrate.simulated`).
Errors are signed, measured minus true. The plane offset is given three ways: d,
the plane's distance from the camera centre (the issue's number); the gap between
the measured and the true plane at the laser points the fit used; and its largest
value over the part of the plane the camera sees at heights 0-20 mm. The last rows
compare what a scan sees: the points the measured and the true calibration
triangulate from the same pixels over that field, in the sensor frame.

{error_table(errors)}

Truth RMSE (µm, `truth_rmse_mm` of the scan's metrics) of adaptive scans (the
paper's linear iteration from sqrt(Ta Tb), scan seed 0, steps of {step_mm:g} mm
instead of the parts' 0.2 mm, to keep the cost at a few minutes) with the true
calibration and with each measured one; the frames are the same, only the
triangulation differs:

| part | true calibration | {seeds} | ratio, mean | ratio, worst |
| --- | --- |{" --- |" * len(errors)} --- | --- |
{chr(10).join(scans)}

{READING}
"""


def write_section(results_md: Path, text: str) -> None:
    """Put ``text`` in place of the file's "Calibration error" section, or append it."""
    old = results_md.read_text() if results_md.exists() else ""
    head, found, tail = old.partition(HEADING)
    rest = ""
    if found:
        after = tail.find("\n## ")
        rest = tail[after + 1:] if after >= 0 else ""
    head = head.rstrip("\n") + "\n\n" if head.strip() else ""
    results_md.write_text(head + text + ("\n" + rest if rest else ""))


def main(out: Path, seeds: int, step_mm: float) -> Path:
    sims = [simulated_calibration(seed) for seed in range(seeds)]
    errors = [s.errors for s in sims]
    print(error_table(errors), flush=True)
    scans = scan_rows(errors, [s.calibration for s in sims], step_mm)
    path = out / "results.md"
    write_section(path, section(errors, scans, step_mm))
    return path


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parents[1] / "docs")
    ap.add_argument("--seeds", type=int, default=5, help="calibration seeds 0..N-1")
    ap.add_argument("--step-mm", type=float, default=1.0, help="scan step, mm")
    a = ap.parse_args()
    print(main(a.out, a.seeds, a.step_mm))
