"""``stripescan centers IMAGE...``: sub-pixel stripe centres of stripe image files.

Coordinates are (row, col) of the file as given, also with ``--vertical``.
``--overlay F.png`` draws the centres (green) over the gray image the method
saw; it takes one IMAGE.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from stripescan.commands import UsageError, emit
from stripescan.commands.asw import add_image_arguments, check_image_arguments, iter_images
from stripescan.stripe.centers import THETA_W_PX


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_image_arguments(parser)
    parser.add_argument(
        "--method",
        choices=("gravity", "steger"),
        default="gravity",
        help="gray gravity on the 31-px window (default) or Steger's method",
    )
    parser.add_argument(
        "--theta-w",
        type=float,
        default=THETA_W_PX,
        help=f"widest profile that gives a centre, px (default {THETA_W_PX:g})",
    )
    parser.add_argument("--overlay", metavar="F.png", help="write the centres over the image")


def draw_centers(
    gray: npt.NDArray[np.uint8],
    rows: npt.NDArray[np.float64],
    cols: npt.NDArray[np.float64],
    *,
    color_bgr: tuple[int, int, int] = (0, 255, 0),
) -> npt.NDArray[np.uint8]:
    """(H, W, 3) BGR picture of ``gray`` with a 3-pixel dot at each (row, col) centre.

    ``gray`` may also be a BGR picture already (to draw a second set of centres).
    """
    if gray.ndim == 3:
        picture = gray.copy()
    else:
        picture = np.asarray(cv2.cvtColor(gray, cv2.COLOR_GRAY2BGR), dtype=np.uint8)
    r = np.round(rows).astype(np.int64)
    c = np.round(cols).astype(np.int64)
    h, w = gray.shape[:2]
    for dr in (-1, 0, 1):
        rr = np.clip(r + dr, 0, h - 1)
        picture[rr, np.clip(c, 0, w - 1)] = color_bgr
    return picture


def run(args: argparse.Namespace) -> int:
    from stripescan.stripe import extract_centers
    from stripescan.stripe.bpnn import default_model

    check_image_arguments(args)
    if args.theta_w <= 0:
        raise UsageError(f"--theta-w must be > 0 px, got {args.theta_w:g}")
    if args.overlay and len(args.images) != 1:
        raise UsageError(f"--overlay takes one IMAGE, got {len(args.images)}")
    if args.overlay and Path(args.overlay).suffix.lower() not in (".png", ".bmp", ".jpg", ".tif"):
        raise UsageError(f"--overlay {args.overlay}: give a .png (or .bmp, .jpg, .tif) file")
    try:
        model = default_model()
    except FileNotFoundError as exc:
        raise UsageError(str(exc)) from None
    records: list[dict[str, Any]] = []
    lines: list[str] = []
    failed = False
    for name, image, problem in iter_images(args, "centers"):
        if image is None:
            failed = True
            records.append({"file": name, "error": problem})
            continue
        centers = extract_centers(
            image,
            method=args.method,
            theta_g=args.theta_g,
            theta_w=args.theta_w,
            interval=args.interval,
            model=model,
        )
        rows, cols = centers.rows, centers.columns.astype(np.float64)
        if args.vertical:  # the image was transposed: swap back to the file's (row, col)
            rows, cols = cols, rows
        records.append(
            {
                "file": name,
                "count": centers.count,
                "method": centers.method,
                "sampled_columns": centers.sampled,
                "dark_columns": centers.dark,
                "too_wide_columns": centers.too_wide,
                "rows": rows,
                "cols": cols,
            }
        )
        lines.append(
            f"{name}: {centers.count} centres of {centers.sampled} columns "
            f"({centers.dark} below theta_g, {centers.too_wide} wider than theta_w; "
            f"{centers.method})"
        )
        if args.overlay:
            gray = np.ascontiguousarray(image.T) if args.vertical else image
            if not cv2.imwrite(args.overlay, draw_centers(gray, rows, cols)):
                raise UsageError(f"--overlay {args.overlay}: could not write the file")
    if getattr(args, "json", False):
        emit(args, records, "")
    elif lines:
        print("\n".join(lines))
    return 2 if failed else 0
