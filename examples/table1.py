"""Reproduce the paper's Table 1, Fig. 10 and Fig. 11 on the held-out verification stripes.

Writes ``docs/table1.md``, ``docs/fig10_widths.png`` and ``docs/fig11_interval.png``:
ASW by GF and by the BPNN on the six verification stripes (wave, random,
smooth, arc; under, normal and over exposed), their deviation, the time per
frame of each method, the per-column widths, and the effect of the sampling
interval; then the stripe pipeline's speed figures on a 1280 x 960 frame.

Run: ``.venv/bin/python examples/table1.py [--out DIR] [--quick]``.
"""

from __future__ import annotations

import argparse
import platform
import time
from collections.abc import Callable
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from stripescan.stripe import default_model, measure_asw  # noqa: E402
from stripescan.stripe.benchmark import run_stripe_benchmarks  # noqa: E402
from stripescan.stripe.gaussfit import column_background, gaussian_fit  # noqa: E402
from stripescan.stripe.profiles import extract_profiles  # noqa: E402
from stripescan.training.simdata import verification_frames  # noqa: E402

INTERVALS = (1, 5, 10, 15, 20)
ROOT = Path(__file__).resolve().parents[1]


def median_ms(fn: Callable[[], object], repeats: int) -> float:
    """Median wall time of ``fn`` over ``repeats`` calls, ms."""
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times) * 1e3)


def gf_column_by_column_ms(image: np.ndarray) -> float:
    """GF of every effective column, one column at a time, as a plain loop would (ms)."""
    t0 = time.perf_counter()
    profiles = extract_profiles(image)
    background = column_background(image, profiles.columns)
    valid = profiles.valid
    for i in range(profiles.columns.size):
        gaussian_fit(profiles.windows[i : i + 1], background=background[i : i + 1],
                     valid=valid[i : i + 1])
    return (time.perf_counter() - t0) * 1e3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "docs")
    parser.add_argument("--quick", action="store_true", help="few repeats (a smoke run)")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    fast, slow = (5, 2) if args.quick else (200, 7)
    model = default_model()
    frames = verification_frames(seed=0)

    rows = []
    interval_rows = []
    fig10, axes10 = plt.subplots(2, 3, figsize=(13, 6.5), sharey=False)
    for vf, ax in zip(frames, axes10.ravel(), strict=True):
        image = vf.image
        gf = measure_asw(image, method="gf")
        nn = measure_asw(image, method="bpnn", model=model)
        assert gf.asw is not None and nn.asw is not None
        t_gf = median_ms(lambda im=image: measure_asw(im, method="gf"), slow)
        t_nn = median_ms(lambda im=image: measure_asw(im, model=model), fast)
        t_loop = float("nan") if args.quick else gf_column_by_column_ms(image)
        rows.append((vf, gf, nn, t_gf, t_nn, t_loop))
        ax.plot(gf.columns, gf.widths, ".", ms=2, label="GF", color="tab:blue")
        ax.plot(nn.columns, nn.widths, ".", ms=2, label="BPNN", color="tab:orange")
        ax.set_title(f"({vf.stripe.label}) {vf.stripe.part[7:]}, {vf.stripe.exposure} exposed")
        ax.set_xlabel("column (px)")
        ax.set_ylabel("width C_v (px)")
        ax.legend(loc="upper right", markerscale=4)
        for interval in INTERVALS:
            asw = measure_asw(image, model=model, interval=interval).asw
            t = median_ms(lambda im=image, k=interval: measure_asw(im, model=model, interval=k),
                          fast)
            interval_rows.append((vf.stripe.label, interval, asw, t))
    fig10.suptitle("Cross-section widths by GF and BPNN (paper Fig. 10)")
    fig10.tight_layout()
    fig10.savefig(args.out / "fig10_widths.png", dpi=90)

    fig11, (ax_a, ax_b) = plt.subplots(1, 2, figsize=(11, 4))
    for label in "abcdef":
        pts = [(k, a, t) for (lab, k, a, t) in interval_rows if lab == label]
        ax_a.plot([p[0] for p in pts], [np.nan if p[1] is None else p[1] for p in pts], "o-",
                  label=f"({label})")
        ax_b.plot([p[0] for p in pts], [p[2] for p in pts], "o-", label=f"({label})")
    ax_a.set_xlabel("sampling interval (px)")
    ax_a.set_ylabel("ASW, BPNN (px)")
    ax_b.set_xlabel("sampling interval (px)")
    ax_b.set_ylabel("time per frame (ms)")
    ax_a.legend(ncol=3)
    ax_a.set_title("(a) average stripe width")
    ax_b.set_title("(b) run time")
    fig11.suptitle("Influence of the sampling interval (paper Fig. 11)")
    fig11.tight_layout()
    fig11.savefig(args.out / "fig11_interval.png", dpi=90)

    bench = run_stripe_benchmarks(repeats=20 if args.quick else 300, model=model)
    (args.out / "table1.md").write_text(render(rows, interval_rows, bench, args.quick))
    print(f"wrote {args.out / 'table1.md'}, fig10_widths.png, fig11_interval.png")


def render(rows: list, interval_rows: list, bench: dict[str, float], quick: bool) -> str:
    head = "| | " + " | ".join(f"({vf.stripe.label})" for vf, *_ in rows) + " |"
    sep = "| --- " * (len(rows) + 1) + "|"

    def line(name: str, values: list[str]) -> str:
        return f"| {name} | " + " | ".join(values) + " |"

    devs = [abs(nn.asw - gf.asw) for _, gf, nn, *_ in rows]
    rel = [abs(nn.asw - gf.asw) / gf.asw for _, gf, nn, *_ in rows]
    table = "\n".join([
        head, sep,
        line("stripe", [f"{vf.stripe.part[7:]}, {vf.stripe.exposure}" for vf, *_ in rows]),
        line("exposure (ms)", [f"{vf.exposure_ms:.3f}" for vf, *_ in rows]),
        line("effective columns", [str(gf.effective_columns) for _, gf, *_ in rows]),
        line("ASW GF (px)", [f"{gf.asw:.4f}" for _, gf, *_ in rows]),
        line("ASW BPNN (px)", [f"{nn.asw:.4f}" for _, _, nn, *_ in rows]),
        line("deviation (px)", [f"{d:.4f}" for d in devs]),
        line("relative deviation", [f"{r * 100:.2f}%" for r in rel]),
        line("time GF, vectorised (ms)", [f"{r[3]:.2f}" for r in rows]),
        line("time GF, column by column (ms)",
             ["n/a" if np.isnan(r[5]) else f"{r[5]:.0f}" for r in rows]),
        line("time BPNN (ms)", [f"{r[4]:.3f}" for r in rows]),
        line("BPNN / GF vectorised", [f"{r[4] / r[3] * 100:.1f}%" for r in rows]),
        line("BPNN / GF column by column",
             ["n/a" if np.isnan(r[5]) else f"{r[4] / r[5] * 100:.3f}%" for r in rows]),
    ])
    labels = [vf.stripe.label for vf, *_ in rows]
    ihead = "| interval (px) | " + " | ".join(f"({lab}) ASW" for lab in labels) + \
        " | max change vs 1 | time (ms, mean of a-f) |"
    isep = "| --- " * (len(labels) + 3) + "|"
    ilines = []
    for k in INTERVALS:
        asws = {lab: a for (lab, kk, a, t) in interval_rows if kk == k}
        base = {lab: a for (lab, kk, a, t) in interval_rows if kk == 1}
        times = [t for (lab, kk, a, t) in interval_rows if kk == k]
        changes = [abs(asws[lab] - base[lab]) / base[lab] for lab in labels
                   if asws[lab] is not None and base[lab] is not None]
        cells = ["n/a" if asws[lab] is None else f"{asws[lab]:.3f}" for lab in labels]
        ilines.append(f"| {k} | " + " | ".join(cells)
                      + f" | {max(changes, default=float('nan')) * 100:.2f}% "
                      f"| {np.mean(times):.3f} |")
    b = bench
    note = "\n**Quick run (few repeats): timings are rough.**\n" if quick else ""
    return f"""# Table 1: GF vs BPNN on the verification stripes

Generated by `.venv/bin/python examples/table1.py` ({platform.processor() or platform.machine()},
Python {platform.python_version()}, one process; timings are medians of
repeated calls with `time.perf_counter`). The six held-out stripes are
rendered by the simulator from the verification parts (never used in
training), each at the exposure whose GF ASW hits the wanted value: (a)
normal wave, (b, f) under exposed random, (c, e) over exposed smooth, (d)
normal arc, as the paper's Fig. 9.
{note}
{table}

Paper (Table 1): deviation at most 0.0403, relative (its text says pixels,
but its ASW rows give 0.197 px, 2.79%, for stripe (a)), so at most 4.03%; BPNN
0.43-0.95% of GF's time with a per-column GF taking 1.1-2.8 s per frame.
Here the deviation is at most {max(devs):.4f} px ({max(rel) * 100:.2f}%). Our GF is
itself vectorised (all columns' Gauss-Newton systems solved at once), so the
BPNN's share of its time is larger than the paper's; against GF run column by
column, as the paper's timings suggest, the BPNN takes well under 1%.

![Fig. 10](fig10_widths.png)

## Fig. 11: sampling interval (BPNN)

{ihead}
{isep}
{chr(10).join(ilines)}

![Fig. 11](fig11_interval.png)

## Speed on a 1280 x 960 frame (`stripescan.stripe.benchmark`)

The synthetic benchmark frame ({b['effective_columns']:.0f} effective columns, part
saturated), one core:

| figure | ms per frame |
| --- | --- |
| profiles (effective columns, peaks, windows), interval 1 | {b['profiles_interval1_ms']:.3f} |
| BPNN ASW, interval 1 | {b['bpnn_asw_interval1_ms']:.3f} |
| BPNN ASW, interval 10 | {b['bpnn_asw_interval10_ms']:.3f} |
| GF ASW, interval 1 (vectorised) | {b['gf_asw_interval1_ms']:.2f} |
| GF ASW, interval 10 | {b['gf_asw_interval10_ms']:.2f} |
| GF / BPNN, interval 1 | {b['gf_over_bpnn_interval1']:.0f} x |
| centres, gray gravity (with BPNN widths for theta_w) | {b['centers_gravity_ms']:.3f} |
| centres, Steger | {b['centers_steger_ms']:.2f} |
"""


if __name__ == "__main__":
    main()
