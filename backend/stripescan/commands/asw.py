"""``stripescan asw IMAGE...``: average stripe width of stripe image files.

One line per file (``--json``: a list of objects). A file that cannot be read
gets one line on stderr naming it and the problem; the others still get their
result, and the command ends with exit code 2.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterator
from typing import Any

import numpy as np
import numpy.typing as npt

from stripescan.commands import UsageError, emit
from stripescan.imageio import CHANNELS, ImageReadError, read_stripe_image
from stripescan.stripe.profiles import THETA_G


def add_image_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments shared by the commands that read stripe image files."""
    parser.add_argument("images", nargs="+", metavar="IMAGE", help="stripe image files")
    parser.add_argument(
        "--channel",
        choices=CHANNELS,
        default="red",
        help="color images: the laser's channel (default red)",
    )
    parser.add_argument(
        "--vertical", action="store_true", help="the stripe runs down the rows"
    )
    parser.add_argument(
        "--background", metavar="F", help="laser-off frame to subtract from every image"
    )
    parser.add_argument(
        "--interval", type=int, default=1, help="sampling interval of the columns, px (default 1)"
    )
    parser.add_argument(
        "--theta-g",
        type=float,
        default=THETA_G,
        help=f"minimum peak gray of an effective column (default {THETA_G})",
    )


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_image_arguments(parser)
    parser.add_argument(
        "--method",
        choices=("bpnn", "gf"),
        default="bpnn",
        help="bpnn (real time, default) or gf (Gaussian fitting reference)",
    )


def check_image_arguments(args: argparse.Namespace) -> None:
    """Refuse bad options before any file is read."""
    if args.interval < 1:
        raise UsageError(f"--interval must be >= 1 px, got {args.interval}")
    if not 0 <= args.theta_g <= 255:
        raise UsageError(f"--theta-g must be within 0..255, got {args.theta_g:g}")


def iter_images(
    args: argparse.Namespace, command: str
) -> Iterator[tuple[str, npt.NDArray[np.uint8] | None, str | None]]:
    """Yield (file, image, None) per IMAGE; (file, None, problem) after reporting a bad one."""
    background = None
    if args.background:
        try:
            background = read_stripe_image(
                args.background, channel=args.channel, vertical=args.vertical
            )
        except ImageReadError as exc:
            raise UsageError(f"--background {args.background}: {exc}") from None
    for name in args.images:
        try:
            image = read_stripe_image(
                name, channel=args.channel, vertical=args.vertical, background=background
            )
        except ImageReadError as exc:
            print(f"stripescan {command}: error: {name}: {exc}", file=sys.stderr)
            yield name, None, str(exc)
            continue
        yield name, image, None


def run(args: argparse.Namespace) -> int:
    from stripescan.stripe import measure_asw

    check_image_arguments(args)
    try:
        from stripescan.stripe.bpnn import default_model

        model = default_model() if args.method == "bpnn" else None
    except FileNotFoundError as exc:
        raise UsageError(str(exc)) from None
    records: list[dict[str, Any]] = []
    lines: list[str] = []
    failed = False
    for name, image, problem in iter_images(args, "asw"):
        if image is None:
            failed = True
            records.append({"file": name, "error": problem})
            continue
        result = measure_asw(
            image, method=args.method, interval=args.interval, theta_g=args.theta_g, model=model
        )
        record: dict[str, Any] = {
            "file": name,
            "asw_px": result.asw,
            "effective_columns": result.effective_columns,
            "sampled_columns": result.sampled,
            "method": result.method,
            "interval": result.interval,
        }
        if result.asw is None:
            record["reason"] = result.reason
            lines.append(f"{name}: no ASW ({result.reason})")
        else:
            lines.append(
                f"{name}: ASW {result.asw:.3f} px over {result.effective_columns} effective "
                f"columns of {result.sampled} ({result.method}, interval {result.interval})"
            )
        records.append(record)
    if getattr(args, "json", False):
        emit(args, records, "")
    elif lines:
        print("\n".join(lines))
    return 2 if failed else 0
