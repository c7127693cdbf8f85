"""A part's runs side by side: the paper's Ta/Tb-fixed against adaptive runs (sec.
6.3-6.5, Fig. 13-17), and the baselines an operator would pick instead.

The runs, by label (:data:`RUN_LABELS`, in this order):

- ``Ta``, ``Tb``: fixed at the settled exposures of the most and least reflective
  profiles (:func:`stripescan.scan.settle.find_ta_tb`);
- ``best_fixed``: fixed at the exposure with the most points per frame over a
  coarse sweep (:mod:`stripescan.experiments.baselines`, 8 exposures log-spaced from Ta/2
  to 2 Tb, 9 profiles, the counts smoothed over neighbouring exposures; the sweep's cost is reported apart, as ``best_fixed_sweep``);
- ``fixed_oracle``: fixed at the sweep's oracle exposure (simulation only: the lowest
  truth RMSE among the exposures with at least half the most points per frame), the
  ceiling of fixed exposure;
- ``intensity``: adaptive under the intensity auto-exposure (the median of the
  column peaks at ``target_dn``);
- ``adaptive``: the paper's linear iteration; ``adaptive_<name>`` another ASW
  controller (``adaptive_secant``); these two (:data:`PAPER_RUNS`) drop their
  out-of-band frames as the paper does (R_eff, R_in, dropped frames), where an
  operator's adaptive scan retakes them (``ScanConfig.out_of_band``);
- ``multi_exposure``: 3 exposures per profile log-spaced from Ta to Tb;
- ``clip_share``, ``well_exposed``: adaptive under our controllers
  (:mod:`stripescan.control.clipshare`, :mod:`stripescan.control.wellexposed`).

Every adaptive and multi-exposure run starts at (or is centred on) sqrt(Ta Tb).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any, Literal, get_args

import numpy as np

from stripescan.devices.factory import RigFactory
from stripescan.experiments.baselines import find_best_fixed, log_exposures_ms
from stripescan.experiments.matched import comparison_verdict, run_points
from stripescan.parts import load_part
from stripescan.recording.outputs import report, write_json_atomic
from stripescan.recording.records import ScanConfig, ScanResult
from stripescan.scan.engine import run_scan
from stripescan.scan.metrics import truth_normal_errors
from stripescan.scan.settle import find_ta_tb

RunLabel = Literal["Ta", "Tb", "best_fixed", "fixed_oracle", "intensity", "adaptive", "adaptive_secant",
                   "multi_exposure", "clip_share", "well_exposed"]

RUN_LABELS: tuple[str, ...] = get_args(RunLabel)
"""Every run a comparison offers, in the order it runs them."""

MULTI_EXPOSURES = 3
"""Frames per profile of the comparison's multi-exposure run."""

ENTRY_METRICS = ("R_eff", "R_in", "in_band_fraction", "points", "frames", "frames_per_profile",
                 "points_per_frame", "scan_time_s", "truth_rmse_mm", "truth_bias_mm",
                 "truth_std_mm", "truth_p95_mm", "truth_vertical_rmse_mm", "coverage", "holes",
                 "saturated_share", "out_of_band")
"""The metrics each run's line of compare.json carries."""


def controller_label(name: str) -> str:
    """The comparison label of an adaptive run under controller ``name``."""
    return {"linear": "adaptive", "intensity": "intensity",
            "clip_share": "clip_share", "well_exposed": "well_exposed"}.get(name, f"adaptive_{name}")


def check_labels(labels: Sequence[str]) -> tuple[str, ...]:
    """``labels`` deduplicated, in :data:`RUN_LABELS` order.

    Raises:
        ValueError: an unknown label, or none.
    """
    bad = [lab for lab in labels if lab not in RUN_LABELS]
    if bad or not labels:
        raise ValueError(f"unknown run {', '.join(bad) or '(none given)'} "
                         f"(known: {', '.join(RUN_LABELS)})")
    return tuple(lab for lab in RUN_LABELS if lab in labels)


PAPER_RUNS = ("adaptive", "adaptive_secant")
"""The paper's adaptive runs (sec. 6): they drop their out-of-band frames."""


def run_config(label: str, base: ScanConfig, ta_ms: float, tb_ms: float, *,
               best_fixed_ms: float | None = None,
               oracle_ms: float | None = None) -> ScanConfig:
    """The config of one labelled run (module doc); ``label`` names it for people.

    Raises:
        ValueError: an unknown label, ``best_fixed`` without ``best_fixed_ms`` or
            ``fixed_oracle`` without ``oracle_ms``.
    """
    mid = float(np.sqrt(ta_ms * tb_ms))
    if label in ("Ta", "Tb"):
        t = ta_ms if label == "Ta" else tb_ms
        return replace(base, mode="fixed", exposure_ms=t, label=f"{label} fixed {t:.3g} ms")
    if label == "best_fixed":
        if best_fixed_ms is None:
            raise ValueError("best_fixed needs the sweep's exposure (best_fixed_ms)")
        return replace(base, mode="fixed", exposure_ms=best_fixed_ms,
                       label=f"best fixed {best_fixed_ms:.3g} ms")
    if label == "fixed_oracle":
        if oracle_ms is None:
            raise ValueError("fixed_oracle needs the sweep's oracle exposure (oracle_ms): a "
                             "part with a known truth (a simulated part)")
        return replace(base, mode="fixed", exposure_ms=oracle_ms,
                       label=f"fixed oracle {oracle_ms:.3g} ms")
    if label == "multi_exposure":
        n = MULTI_EXPOSURES
        ratio = max((tb_ms / ta_ms) ** (1.0 / (n - 1)), 1.0)
        return replace(base, mode="multi_exposure", exposure_ms=mid, exposures=n,
                       exposure_ratio=ratio, label=f"multi-exposure {n} x ({ta_ms:.3g}..{tb_ms:.3g} ms)")
    name = {"adaptive": "linear", "intensity": "intensity", "clip_share": "clip_share",
            "well_exposed": "well_exposed"}.get(label)
    if name is None and label.startswith("adaptive_"):
        name = label.removeprefix("adaptive_")
    if name is None:
        raise ValueError(f"unknown run {label!r}")
    # the paper's runs keep the paper's definitions: an out-of-band frame is dropped
    # (R_eff, R_in, dropped frames, sec. 6.5); other ASW runs keep the operator's rule
    policy = "drop" if label in PAPER_RUNS else base.out_of_band
    return replace(base, mode="adaptive", controller=name, label=f"adaptive ({name})",
                   exposure_ms=mid, out_of_band=policy)


def comparison_runs(base: ScanConfig, ta_ms: float, tb_ms: float,
                    controllers: tuple[str, ...] = ("linear",), *,
                    labels: Sequence[str] | None = None,
                    best_fixed_ms: float | None = None,
                    oracle_ms: float | None = None) -> list[tuple[str, ScanConfig]]:
    """The runs of a comparison: (short label, config) pairs.

    Args:
        base: the settings every run shares.
        ta_ms, tb_ms: Ta and Tb, ms.
        controllers: without ``labels``: Ta, Tb and one adaptive run per controller
            (the paper's comparison, sec. 6.3).
        labels: these runs (:data:`RUN_LABELS`), in that order.
        best_fixed_ms: the exposure of ``best_fixed``.
        oracle_ms: the exposure of ``fixed_oracle``.
    """
    chosen = (list(labels) if labels is not None
              else ["Ta", "Tb", *(controller_label(n) for n in controllers)])
    return [(lab, run_config(lab, base, ta_ms, tb_ms, best_fixed_ms=best_fixed_ms,
                             oracle_ms=oracle_ms))
            for lab in chosen]


def best_fixed_sweep_ms(ta_ms: float, tb_ms: float,
                        limits_ms: tuple[float, float] = (0.05, 50.0)) -> tuple[float, ...]:
    """The exposures of the best-fixed sweep: 8 log-spaced from Ta/2 to 2 Tb (clamped)."""
    lo, hi = max(ta_ms / 2, limits_ms[0]), min(tb_ms * 2, limits_ms[1])
    return log_exposures_ms(lo, max(hi, lo))


def compare_part(part: str, out_dir: Path, *, controllers: tuple[str, ...] = ("linear", "secant"),
                 labels: Sequence[str] | None = None, base: ScanConfig | None = None,
                 plots: bool = True, rig_factory: RigFactory | None = None) -> dict[str, Any]:
    """Run a part's comparison; write compare.json (and plots) under ``out_dir``, each
    run's files in its own folder.

    Args:
        part: the part's name or manifest path.
        out_dir: where to write.
        controllers: without ``labels``: Ta, Tb, best_fixed, intensity, one adaptive
            run per controller, multi_exposure (the default: all of :data:`RUN_LABELS`).
        labels: these runs only.
        base: the settings every run shares.
        plots: write the PNG plots.
        rig_factory: makes the rigs (the simulator by default).
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    base = replace(base or ScanConfig(part=part), part=part)
    chosen = check_labels(labels) if labels is not None else tuple(
        dict.fromkeys(["Ta", "Tb", "best_fixed", "intensity",
                       *(controller_label(n) for n in controllers), "multi_exposure"]))
    ta, tb = find_ta_tb(part, seed=base.seed, target_px=base.target_px, band_px=base.band_px,
                        rig_factory=rig_factory)
    payload: dict[str, Any] = {"part": part, "Ta_ms": ta, "Tb_ms": tb}
    best = oracle = None
    if "best_fixed" in chosen or "fixed_oracle" in chosen:
        sweep = find_best_fixed(part, seed=base.seed, exposures_ms=best_fixed_sweep_ms(ta, tb),
                                rig_factory=rig_factory)
        best, oracle = sweep.best_points_ms, sweep.oracle_ms
        payload["best_fixed_sweep"] = sweep.to_dict()
    results: list[tuple[str, ScanResult]] = []
    entries = []
    for label, cfg in comparison_runs(base, ta, tb, labels=chosen, best_fixed_ms=best,
                                      oracle_ms=oracle):
        result = run_scan(cfg, out_dir=out_dir / label, rig_factory=rig_factory)
        results.append((label, result))
        entries.append(_entry(label, result))
    payload["runs"] = entries
    payload["verdict"] = result_verdict(results)
    write_json_atomic(out_dir / "compare.json", payload)
    if plots:
        plot_comparison(results, out_dir, part=part, band_px=base.band_px)
    return payload


def result_verdict(results: Sequence[tuple[str, ScanResult]]) -> dict[str, Any]:
    """The comparison's verdict (:func:`stripescan.experiments.matched.comparison_verdict`)
    on its runs' points matched by (profile, column); every run is of one part."""
    if not results:
        return comparison_verdict({}, {})
    part = load_part(results[0][1].config.part)
    runs = {label: run_points(res.records, res.point_props,
                              truth_normal_errors(res.points, part)) for label, res in results}
    return comparison_verdict(runs, {label: res.metrics.get("truth_rmse_mm")
                                     for label, res in results})


def _entry(label: str, result: ScanResult) -> dict[str, Any]:
    """One run's line of compare.json."""
    r, cfg, m = report(result), result.config, result.metrics
    return {"label": label, "mode": cfg.mode, "controller": r["controller"],
            "exposure_ms": cfg.exposure_ms, **{k: m.get(k) for k in ENTRY_METRICS},
            "exposures_ms": m.get("exposures_ms"), "dir": label}


_COLORS = ("#999", "#777", "#555", "#e9c46a", "#e76f51", "#2a9d8f", "#264653")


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
        ax.bar(labels, vals, color=[_COLORS[i % len(_COLORS)] for i in range(len(vals))])
        ax.tick_params(axis="x", labelrotation=30, labelsize=7)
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
