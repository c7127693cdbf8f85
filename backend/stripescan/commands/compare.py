"""`stripescan compare`: Ta-fixed, Tb-fixed and adaptive runs of one part."""

from __future__ import annotations

import argparse

from stripescan.commands import UsageError, emit, rigs_of
from stripescan.commands.scan import add_scan_options, base_config
from stripescan.control import CONTROLLERS
from stripescan.scan.compare import compare_part


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_scan_options(p)
    p.add_argument("--controllers", default="linear,secant",
                   help="adaptive controllers to run, comma separated (linear = the paper's)")
    p.add_argument("--no-plots", action="store_true")


def run(args: argparse.Namespace) -> int:
    names = tuple(n.strip() for n in args.controllers.split(",") if n.strip())
    bad = [n for n in names if n not in CONTROLLERS]
    if not names or bad:
        raise UsageError(f"--controllers: unknown {', '.join(bad) or '(none given)'} "
                         f"(known: {', '.join(sorted(CONTROLLERS))})")
    base = base_config(args)
    payload = compare_part(args.part, args.out, controllers=names, base=base,
                           plots=not args.no_plots, rig_factory=rigs_of(args))
    lines = [f"{payload['part']}: Ta {payload['Ta_ms']:.3f} ms, Tb {payload['Tb_ms']:.3f} ms"]
    for r in payload["runs"]:
        rmse = r["truth_rmse_mm"]
        lines.append(f"  {r['label']:18s} {r['mode']:8s} R_eff {100 * r['R_eff']:5.1f}%  "
                     f"R_in {100 * r['R_in']:5.1f}%  in band {100 * r['in_band_fraction']:5.1f}%  "
                     f"points {r['points']:7d}  truth RMSE "
                     f"{'-' if rmse is None else f'{rmse:.4f}'} mm")
    emit(args, payload, "\n".join(lines))
    return 0
