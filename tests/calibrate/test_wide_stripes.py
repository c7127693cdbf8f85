"""Wide, over-exposed stripes on the board give centres on nearly every lit column
(issue 22): the width limit of the calibration's centres follows the view's stripe
(``calibrate.stripes.width_limit_px``) instead of the scan pipeline's 25 px.

The lit columns are counted here on their own: columns whose brightest pixel of
laser minus laser-off, on the board, reaches :data:`LIT_DN`.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest

from stripescan.calibrate.stripes import board_region_px, board_stripe, width_limit_px
from stripescan.geometry.chessboard import find_corners
from stripescan.imageio import read_stripe_image
from stripescan.sim.board import Chessboard
from stripescan.sim.target import render_calibration_set
from stripescan.stripe import extract_centers

LIT_DN = 50
"""A column is lit where laser minus laser-off reaches this on the board, DN."""
EXPOSURE_SCALE = 12.0
"""The laser views' exposure over the simulator's normal one: the stripe saturates and
reads about 14 px at half maximum on white paper, as the FabScanPi's real one."""
STRIPES = Path(__file__).resolve().parents[1] / "data" / "real_stripes"


@pytest.fixture(scope="module")
def wide_set(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[dict[str, Any]],
                                                                dict[str, Any]]:
    folder = tmp_path_factory.mktemp("wide")
    manifest = render_calibration_set(folder, seed=0, board_views=0, laser_views=2,
                                      laser_exposure_scale=EXPOSURE_SCALE)
    return (folder, json.loads(manifest.read_text())["views"],
            json.loads((folder / "truth.json").read_text()))


def _squares_mask(truth: dict[str, Any], view: dict[str, Any], shape: tuple[int, ...]
                  ) -> np.ndarray:
    """(H, W) bool: the board's squares in the image (the truth's camera and pose)."""
    K = np.array([[truth["fx"], 0, truth["cx"]], [0, truth["fy"], truth["cy"]], [0, 0, 1]])
    R, t = np.array(view["R_cb"]), np.array(view["t_cb_mm"])
    X = Chessboard().outline(pattern=True) @ R.T + t
    px = (X @ K.T)[:, :2] / X[:, 2:]
    mask = np.zeros(shape[:2], np.uint8)
    cv2.fillPoly(mask, [np.round(px).astype(np.int32).reshape(-1, 1, 2)], 1)
    return mask > 0


def _half_max_px(diff: np.ndarray, columns: np.ndarray) -> np.ndarray:
    """Pixels at or above half the column's maximum, per column (the stripe's FWHM)."""
    d = diff[:, columns].astype(np.float64)
    return np.asarray((d >= 0.5 * d.max(axis=0)).sum(axis=0))


@pytest.mark.parametrize("k", [0, 1])
def test_an_over_exposed_simulated_stripe_gives_centres_on_90_percent_of_its_columns(
        wide_set: tuple[Path, list[dict[str, Any]], dict[str, Any]], k: int) -> None:
    folder, views, truth = wide_set
    view, true_view = views[k], truth["views"][k]
    on = cv2.imread(str(folder / view["laser"]), cv2.IMREAD_GRAYSCALE).astype(np.int16)
    off = cv2.imread(str(folder / view["laser_off"]), cv2.IMREAD_GRAYSCALE).astype(np.int16)
    diff = np.clip(on - off, 0, 255).astype(np.uint8)
    mask = _squares_mask(truth, true_view, diff.shape)
    lit = np.flatnonzero(np.where(mask, diff, 0).max(axis=0) >= LIT_DN)
    assert lit.size > 500
    fwhm = _half_max_px(np.where(mask, diff, 0), lit)
    print(f"\nview {k}: {lit.size} lit columns, FWHM median {np.median(fwhm):.0f} px, "
          f"90th percentile {np.percentile(fwhm, 90):.0f} px")
    assert np.percentile(fwhm, 90) >= 10  # wide: C = 6 sigma over 25 px
    corners = find_corners(cv2.imread(str(folder / view["board"]), cv2.IMREAD_GRAYSCALE), 9, 6)
    assert corners is not None
    K = np.array([[truth["fx"], 0, truth["cx"]], [0, truth["fy"], truth["cy"]], [0, 0, 1]])
    rvec = cv2.Rodrigues(np.array(true_view["R_cb"]))[0].ravel()
    region = board_region_px(9, 6, Chessboard().square_mm, None, rvec,
                             np.array(true_view["t_cb_mm"]), K, np.zeros(5))
    stripe = board_stripe(diff, corners, K, np.zeros(5), region_px=region)
    fixed = board_stripe(diff, corners, K, np.zeros(5), region_px=region, theta_w=25.0)
    print(f"centres: {stripe.count} (theta_w {stripe.width_limit_px:.0f} px), "
          f"{fixed.count} at 25 px")
    on_lit = np.isin(np.round(stripe.cols).astype(int), lit)
    assert on_lit.sum() >= 0.9 * lit.size
    assert stripe.width_limit_px > 25.0
    assert fixed.count < 0.8 * lit.size  # the fixed limit drops many (the old code)


@pytest.mark.parametrize(("name", "background", "upright"), [
    ("3dss_laser.png", "3dss_laser_background.png", True),
    ("fabscan_1_1_000.jpg", None, False),
    ("fabscan_1_1_050.jpg", None, False),
])
def test_real_wide_stripes_give_centres_on_90_percent_of_their_lit_columns(
        name: str, background: str | None, upright: bool) -> None:
    """Real frames (tests/data/real_stripes): 3DScanScience's line on a plaster bust
    (not a board: there is none in that frame) and two FabScanPi frames of a figurine on
    its turntable plate, the stripe 12-14 px wide at half maximum."""
    image = read_stripe_image(STRIPES / name, channel="red",
                              background=None if background is None else STRIPES / background)
    if upright:
        image = np.ascontiguousarray(image.T)
    lit = np.flatnonzero(image.max(axis=0) >= 2 * LIT_DN)  # room light: a higher bar
    limit = width_limit_px(image)
    centres = extract_centers(image, theta_w=limit)
    fixed = extract_centers(image, theta_w=25.0)
    print(f"\n{name}: {lit.size} lit columns, {np.isin(centres.columns, lit).sum()} with "
          f"centres at theta_w {limit:.0f} px, {np.isin(fixed.columns, lit).sum()} at 25 px")
    assert np.isin(lit, centres.columns).mean() >= 0.9
    assert np.isin(lit, fixed.columns).mean() < 0.3


@pytest.mark.parametrize("sigma_px", [1.5, 5.0, 12.0])
def test_half_max_widths_read_six_sigma_of_a_gaussian_stripe(sigma_px: float) -> None:
    """A Gaussian stripe of known sigma (peak 200 DN over 10 DN) reads C = 6 sigma,
    within the 1-px rounding of its half-maximum run, whatever its width."""
    from stripescan.calibrate.stripes import half_max_widths

    rows = np.arange(400, dtype=np.float64)[:, None]
    centre = 200.3 + 0.01 * np.arange(300)[None, :]
    image = np.round(10 + 200 * np.exp(-0.5 * ((rows - centre) / sigma_px) ** 2))
    widths = half_max_widths(image.astype(np.uint8))
    assert widths.shape == (300,)
    step = 6.0 / 2.3548  # one pixel of half-maximum run, in C
    assert np.abs(np.median(widths) - 6.0 * sigma_px) <= step
