"""The ``stripescan`` command.

Each sub-command lives in ``stripescan.commands.<name>`` and exposes
``add_arguments(parser)`` and ``run(args) -> int``. Bad input raises
:class:`stripescan.commands.UsageError`, which ends the command with exit code 2
and one line on stderr saying what is wrong.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from stripescan.commands import UsageError

# name -> one-line help; the module stripescan.commands.<name> implements it.
COMMANDS: dict[str, str] = {
    "serve": "run the workstation (API, operator UI, 3D view) on 127.0.0.1",
    "scan": "run one headless scan and write cloud.ply, mesh.ply, report.json, frames.csv",
    "reprocess": "replay a recorded run's kept frames with other settings into a new run folder",
    "import": "bring another scanner's recorded turn (FabScanPi) into a run folder and process it",
    "compare": "run Ta, Tb and adaptive scans of one part and write compare.json and plots",
    "study": "run a grid of scans (parts x runs x seeds) on Dask and summarise it with intervals",
    "setpoint": "measure this sensor's favourite stripe width (set point and band) on a part",
    "profile": "measure a sensor profile (thresholds, widths, favourite width) into calibration.json",
    "asw": "average stripe width of stripe image files (simulated or real)",
    "centers": "sub-pixel stripe centres of stripe image files",
    "calibrate": "calibrate camera, laser plane and scan direction from a manifest of images",
    "grab": "take one frame from a GenICam camera (Aravis) to a PNG, with what the camera reports",
    "render": "render one simulated frame of a sample part to a PNG",
    "measure": "measure a job's tools (height, step, groove, ...) on a run's cloud: values, OK/NG",
    "parts": "list the parts (sample and own); 'parts add FILE' adds an own part (STL, height map)",
    "train": "regenerate the BPNN training data and retrain the model in models/",
    "bench": "measure rendering, stripe width, centre and scan speed",
    "db": "the history's database: 'db upgrade' (newest schema), 'db copy --to URL' (PostgreSQL)",
}


MODULES: dict[str, str] = {"import": "imports"}
"""Sub-commands whose module is not named after them (``import`` is a Python keyword)."""


def _module(name: str) -> str:
    return f"stripescan.commands.{MODULES.get(name, name)}"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="stripescan",
        description="Scanning workstation for line structured light sensors "
        "(BPNN stripe width, adaptive exposure).",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, help_text in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.add_argument("--json", action="store_true", help="print the result as JSON")
        module = importlib.import_module(_module(name))
        module.add_arguments(p)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not args.command:
        parser.print_help()
        return 0
    module = importlib.import_module(_module(args.command))
    try:
        return int(module.run(args) or 0)
    except UsageError as exc:
        print(f"stripescan {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"stripescan {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
