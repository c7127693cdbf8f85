"""Fixed (Ta, Tb) against adaptive runs of one part (paper sec. 6.3-6.5, Fig. 13-17)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from stripescan.hardware.factory import RigFactory
from stripescan.scan.engine import run_scan
from stripescan.scan.outputs import report, write_json_atomic
from stripescan.scan.records import ScanConfig, ScanResult
from stripescan.scan.settle import find_ta_tb


def comparison_runs(base: ScanConfig, ta_ms: float, tb_ms: float,
                    controllers: tuple[str, ...] = ("linear",)) -> list[tuple[str, ScanConfig]]:
    """The runs of a comparison (paper sec. 6.3): Ta-fixed, Tb-fixed, and one adaptive
    run per controller starting from the geometric mean of Ta and Tb.

    Returns:
        (short label, config) pairs: "Ta", "Tb", "adaptive" (the paper's linear
        iteration) and "adaptive_<name>" for other controllers; each config's
        ``label`` names the run for people ("Ta fixed 2 ms", "adaptive (linear)").
    """
    runs: list[tuple[str, ScanConfig]] = [
        ("Ta", replace(base, mode="fixed", exposure_ms=ta_ms, label=f"Ta fixed {ta_ms:.3g} ms")),
        ("Tb", replace(base, mode="fixed", exposure_ms=tb_ms, label=f"Tb fixed {tb_ms:.3g} ms")),
    ]
    for name in controllers:
        short = "adaptive" if name == "linear" else f"adaptive_{name}"
        runs.append((short, replace(base, mode="adaptive", controller=name,
                                    label=f"adaptive ({name})",
                                    exposure_ms=float(np.sqrt(ta_ms * tb_ms)))))
    return runs


def compare_part(part: str, out_dir: Path, *, controllers: tuple[str, ...] = ("linear", "secant"),
                 base: ScanConfig | None = None, plots: bool = True,
                 rig_factory: RigFactory | None = None) -> dict[str, Any]:
    """Run Ta-fixed, Tb-fixed and one adaptive run per controller; write compare.json
    (and plots) under ``out_dir``, each run's files in its own folder."""
    out_dir.mkdir(parents=True, exist_ok=True)
    base = replace(base or ScanConfig(part=part), part=part)
    ta, tb = find_ta_tb(part, seed=base.seed, target_px=base.target_px, band_px=base.band_px,
                        rig_factory=rig_factory)
    results: list[tuple[str, ScanResult]] = []
    entries = []
    for label, cfg in comparison_runs(base, ta, tb, controllers):
        result = run_scan(cfg, out_dir=out_dir / label, rig_factory=rig_factory)
        results.append((label, result))
        entries.append(_entry(label, result))
    payload = {"part": part, "Ta_ms": ta, "Tb_ms": tb, "runs": entries}
    write_json_atomic(out_dir / "compare.json", payload)
    if plots:
        plot_comparison(results, out_dir, part=part, band_px=base.band_px)
    return payload


def _entry(label: str, result: ScanResult) -> dict[str, Any]:
    """One run's line of compare.json."""
    r, cfg = report(result), result.config
    return {"label": label, "mode": cfg.mode, "controller": r["controller"],
            "exposure_ms": cfg.exposure_ms, "R_eff": r["R_eff"], "R_in": r["R_in"],
            "in_band_fraction": r["in_band_fraction"], "truth_rmse_mm": r["truth_rmse_mm"],
            "points": r["points"], "coverage": result.metrics.get("coverage"),
            "holes": result.metrics.get("holes"), "frames": result.metrics.get("frames"),
            "dir": label}


def plot_comparison(results: list[tuple[str, ScanResult]], out_dir: Path, *, part: str,
                    band_px: tuple[float, float]) -> list[Path]:
    """PNG plots: ASW traces with the band (Fig. 13b), R_eff per run (Fig. 16), R_in
    per run (Fig. 17), and each run's surface seen from above with its holes (Fig. 14)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    fig, ax = plt.subplots(figsize=(8, 3.5))
    ax.axhspan(*band_px, color="#2a9d8f", alpha=0.15, label="band")
    for label, res in results:
        y = [r.stage_mm for r in res.records]
        w = [np.nan if r.asw_px is None else r.asw_px for r in res.records]
        ax.plot(y, w, lw=1, label=label)
    ax.set(xlabel="stage position (mm)", ylabel="ASW (px)", title=f"{part}: ASW along the scan")
    ax.set_ylim(0, 31)
    ax.legend(fontsize=8)
    fig.tight_layout()
    paths.append(out_dir / "asw_traces.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    for key, title, name in (("R_eff", "ratio of effective points (eq. 14)", "r_eff.png"),
                             ("R_in", "ratio of invalid frames (eq. 15)", "r_in.png")):
        fig, ax = plt.subplots(figsize=(5, 3))
        labels = [lab for lab, _ in results]
        vals = [100 * float(res.metrics.get(key) or 0.0) for _, res in results]
        ax.bar(labels, vals, color=["#999", "#777", "#e76f51", "#2a9d8f"][: len(vals)])
        ax.set(ylabel=f"{key} (%)", title=f"{part}: {title}")
        fig.tight_layout()
        paths.append(out_dir / name)
        fig.savefig(paths[-1], dpi=110)
        plt.close(fig)

    fig, axes = plt.subplots(1, len(results), figsize=(4 * len(results), 3.6), squeeze=False)
    for ax, (label, res) in zip(axes[0], results, strict=True):
        pts = res.points
        surf = res.surface  # computed by the run: no second Delaunay here
        if surf is not None:
            if surf.faces.shape[0]:
                ax.tripcolor(surf.vertices[:, 0], surf.vertices[:, 1], surf.faces,
                             surf.vertices[:, 2], shading="gouraud", cmap="viridis")
        ax.set_aspect("equal")
        ax.set_facecolor("#c03030")  # holes show through in red
        ax.set(title=f"{label}: {len(pts)} points", xlabel="x (mm)", ylabel="y (mm)")
    fig.tight_layout()
    paths.append(out_dir / "surfaces.png")
    fig.savefig(paths[-1], dpi=100)
    plt.close(fig)
    return paths
