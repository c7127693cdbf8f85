"""`stripescan compare`: Ta/Tb-fixed, the baselines and adaptive runs of one part."""

from __future__ import annotations

import argparse

from stripescan.commands import UsageError, emit, require_extra, rigs_of
from stripescan.commands.scan import add_scan_options, base_config
from stripescan.control import CONTROLLERS
from stripescan.experiments.compare import RUN_LABELS, check_labels, compare_part


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_scan_options(p)
    p.add_argument("--controllers", default="linear,secant",
                   help="adaptive controllers to run beside the baselines, comma separated "
                        "(linear = the paper's); ignored with --runs")
    p.add_argument("--runs", default=None,
                   help=f"only these runs, comma separated, of {','.join(RUN_LABELS)} "
                        "(default: all)")
    p.add_argument("--no-plots", action="store_true",
                   help="write no PNG plots (they need matplotlib, the plots extra)")


def _split(text: str) -> tuple[str, ...]:
    return tuple(n.strip() for n in text.split(",") if n.strip())


def run(args: argparse.Namespace) -> int:
    names = _split(args.controllers)
    bad = [n for n in names if n not in CONTROLLERS]
    if not names or bad:
        raise UsageError(f"--controllers: unknown {', '.join(bad) or '(none given)'} "
                         f"(known: {', '.join(sorted(CONTROLLERS))})")
    labels = None
    if args.runs is not None:
        try:
            labels = check_labels(_split(args.runs))
        except ValueError as exc:
            raise UsageError(f"--runs: {exc}") from None
    base = base_config(args)
    if not args.no_plots:  # before any scan runs
        require_extra("matplotlib", "plots", what="plotting", hint=" (or --no-plots)")
    payload = compare_part(args.part, args.out, controllers=names, labels=labels, base=base,
                           plots=not args.no_plots, rig_factory=rigs_of(args))
    lines = [f"{payload['part']}: Ta {payload['Ta_ms']:.3f} ms, Tb {payload['Tb_ms']:.3f} ms"]
    sweep = payload.get("best_fixed_sweep")
    if sweep is not None:
        lines.append(f"  best fixed sweep: {sweep['frames']} frames, most points at "
                     f"{sweep['best_points_ms']:.3f} ms, lowest truth RMSE at "
                     f"{_num(sweep['best_rmse_ms'], 3)} ms")
    for r in payload["runs"]:
        lines.append(f"  {r['label']:16s} {r['mode']:14s} R_eff {100 * r['R_eff']:5.1f}%  "
                     f"R_in {100 * r['R_in']:5.1f}%  points/frame {r['points_per_frame']:7.1f}  "
                     f"frames {r['frames']:5d}  scan {r['scan_time_s']:6.2f} s  truth RMSE "
                     f"{_num(r['truth_rmse_mm'], 4)} mm  bias {_num(r['truth_bias_mm'], 4)} mm")
    emit(args, payload, "\n".join(lines))
    return 0


def _num(value: float | None, digits: int) -> str:
    return "-" if value is None else f"{value:.{digits}f}"
