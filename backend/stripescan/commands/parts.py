"""`stripescan parts`: list the sample parts (or the parts of a directory)."""

from __future__ import annotations

import argparse
from pathlib import Path

from stripescan.commands import UsageError, emit
from stripescan.parts import PartError, list_parts, load_part


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--parts-dir", "--dir", dest="dir", type=Path, default=None,
                   help="a directory of part manifests (default: the shipped sample parts)")


def run(args: argparse.Namespace) -> int:
    if args.dir is not None and not args.dir.is_dir():
        raise UsageError(f"--parts-dir {args.dir}: not a directory")
    rows = []
    for name in list_parts(parts_dir=args.dir):
        try:
            rows.append(load_part(name, parts_dir=args.dir).summary())
        except PartError as exc:
            rows.append({"name": name, "error": str(exc)})
    lines = [f"{'name':22s} {'kind':9s} {'material':22s} {'size mm':>13s} {'scan mm':>13s}"]
    for r in rows:
        if "error" in r:
            lines.append(f"{r['name']:22s} error: {r['error']}")
            continue
        size = "x".join(f"{v:g}" for v in r["size_mm"])
        scan = "-".join(f"{v:g}" for v in r["scan_range_mm"])
        lines.append(f"{r['name']:22s} {r['kind']:9s} {r['material']:22s} {size:>13s} {scan:>13s}")
    emit(args, rows, "\n".join(lines))
    return 0
