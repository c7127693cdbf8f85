"""`stripescan parts`: list the parts (the sample parts, or a directory's, and the
operator's own); `stripescan parts add FILE`: add an own part from an STL or a height map
to the workstation's data directory (what ``POST /api/parts`` does)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from stripescan.commands import UsageError, emit, load_settings
from stripescan.parts import SAMPLE_PARTS_DIR, PartError, list_parts, load_part


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--parts-dir", "--dir", dest="dir", type=Path, default=None,
                   help="a directory of part manifests (default: the shipped sample parts)")
    p.add_argument("--data-dir", type=Path, default=None,
                   help="the workstation's data directory, whose own parts are listed too "
                        "(default: STRIPESCAN_DATA_DIR or ./data)")
    sub = p.add_subparsers(dest="action", metavar="ACTION")
    add = sub.add_parser("add", help="add an own part from an STL or a height map",
                         description="Add an own part to the data directory: an STL (binary "
                         "or ASCII, mm) rasterised from above, or a height map (a gray "
                         "8/16-bit PNG with --height-mm, or a .npy of heights in mm).")
    add.add_argument("file", type=Path, help="the STL, PNG or .npy file")
    add.add_argument("--name", required=True, help="the part's name, [a-z0-9_]{1,64}")
    add.add_argument("--material", required=True, help="a material preset (matt_ceramic, ...)")
    add.add_argument("--pitch-mm", type=float, default=None,
                     help="grid pitch, mm: a height map's pixel pitch (required), an STL's "
                          "rasterisation grid (default 0.2)")
    add.add_argument("--height-mm", type=float, default=None,
                     help="a PNG height map's full-scale height, mm")
    add.add_argument("--range", dest="scan_range", default=None, metavar="START:STOP",
                     help="the scan range, stage mm (default: the whole part)")
    add.add_argument("--step-mm", type=float, default=0.2, help="profile step, mm")
    add.add_argument("--description", default="", help="text for people")
    add.add_argument("--data-dir", dest="add_data_dir", type=Path, default=None,
                     help="the workstation's data directory the part is kept in (default: "
                          "STRIPESCAN_DATA_DIR or ./data)")


def _settings(data_dir: Path | None) -> Any:
    return load_settings({"data_dir": data_dir} if data_dir is not None else {})


def _range(text: str | None) -> tuple[float, float] | None:
    if text is None:
        return None
    try:
        start, stop = (float(v.replace(",", ".")) for v in text.split(":"))
    except ValueError:
        raise UsageError(f"--range {text}: must be START:STOP in mm, e.g. 5:45") from None
    return start, stop


def _add(args: argparse.Namespace) -> int:
    from stripescan.parts.upload import PartSpec
    from stripescan.service.errors import InvalidRequest
    from stripescan.service.ownparts import Upload, add_part, is_heightmap
    from stripescan.store import TransitionError

    settings = _settings(args.add_data_dir or args.data_dir)
    try:
        data = args.file.read_bytes()
    except OSError as exc:
        raise UsageError(f"{args.file}: cannot read ({exc.strerror})") from None
    if len(data) > settings.max_upload_bytes:
        raise UsageError(f"{args.file}: {len(data)} bytes, more than the "
                         f"{settings.max_upload_bytes} accepted (max_upload_bytes)")
    if args.pitch_mm is None and is_heightmap(args.file.name):
        raise UsageError("--pitch-mm: a height map needs its pixel pitch, mm")
    spec = PartSpec(name=args.name, material=args.material, cell_mm=args.pitch_mm or 0.2,
                    scan_range_mm=_range(args.scan_range), step_mm=args.step_mm,
                    description=args.description or f"own part from {args.file.name}")
    try:
        part = add_part(Upload(file_name=args.file.name, data=data, spec=spec,
                               height_mm=args.height_mm), settings=settings)
    except (InvalidRequest, TransitionError) as exc:
        raise UsageError(f"{args.file.name}: {exc}") from None
    summary = part.summary()
    size = " x ".join(f"{v:g}" for v in summary["size_mm"])
    emit(args, summary, f"added {part.name}: {size} mm, {summary['height_mm']:g} mm high, "
         f"{part.material.name}, in {settings.own_parts_dir}")
    return 0


def run(args: argparse.Namespace) -> int:
    if getattr(args, "action", None) == "add":
        return _add(args)
    if args.dir is not None and not args.dir.is_dir():
        raise UsageError(f"--parts-dir {args.dir}: not a directory")
    own = _settings(args.data_dir).own_parts_dir
    dirs = [args.dir if args.dir is not None else SAMPLE_PARTS_DIR, own]
    rows = []
    for name in list_parts(parts_dir=dirs):
        try:
            part = load_part(name, parts_dir=dirs)
            rows.append({**part.summary(), "user": part.source is not None
                         and part.source.resolve().parent == own.resolve()})
        except PartError as exc:
            rows.append({"name": name, "error": str(exc)})
    lines = [f"{'name':22s} {'kind':9s} {'material':22s} {'size mm':>13s} {'scan mm':>13s}"]
    for r in rows:
        if "error" in r:
            lines.append(f"{r['name']:22s} error: {r['error']}")
            continue
        size = "x".join(f"{v:g}" for v in r["size_mm"])
        scan = "-".join(f"{v:g}" for v in r["scan_range_mm"])
        own_mark = "  (own)" if r["user"] else ""
        lines.append(f"{r['name']:22s} {r['kind']:9s} {r['material']:22s} {size:>13s} "
                     f"{scan:>13s}{own_mark}")
    emit(args, rows, "\n".join(lines))
    return 0

