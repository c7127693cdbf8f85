"""Real camera frames (tests/data/real_stripes): BPNN vs GF widths, centres on the stripe."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from stripescan.imageio import read_stripe_image
from stripescan.stripe import THETA_W_PX, extract_centers, measure_asw

REAL = Path(__file__).resolve().parents[1] / "data" / "real_stripes"

FRAMES = {
    "fabscan_000": (REAL / "fabscan_1_1_000.jpg", {}),
    "fabscan_050": (REAL / "fabscan_1_1_050.jpg", {}),
    "3dss": (REAL / "3dss_laser.png",
             {"vertical": True, "background": REAL / "3dss_laser_background.png"}),
}


def _image(name: str) -> np.ndarray:
    path, options = FRAMES[name]
    return read_stripe_image(path, **options)


@pytest.mark.parametrize(("name", "tolerance"),
                         [("fabscan_000", 0.05), ("fabscan_050", 0.05), ("3dss", 0.05)])
def test_bpnn_mean_width_follows_gf_within_theta_w(name: str, tolerance: float) -> None:
    """Acceptance 6: on columns whose GF width is within theta_w = 25 px, the BPNN's
    mean width within 5% of GF's (measured: FabScan under 1%, the plaster bust
    about 3%, docs/real_images.md).

    The plaster bust (3dss) sits on a broad glow pedestal that GF folds into its
    width; the shipped model learnt it from `simdata.pedestal_frame` profiles
    (without them it read 7% narrower).
    """
    image = _image(name)
    gf = measure_asw(image, method="gf")
    nn = measure_asw(image, method="bpnn")
    np.testing.assert_array_equal(gf.columns, nn.columns)
    within = gf.widths <= THETA_W_PX
    assert within.sum() > 50
    gf_mean, nn_mean = gf.widths[within].mean(), nn.widths[within].mean()
    assert abs(nn_mean - gf_mean) / gf_mean < tolerance


@pytest.mark.parametrize("name", ["fabscan_000", "fabscan_050", "3dss"])
def test_centres_follow_the_visible_stripe(name: str) -> None:
    image = _image(name)
    centers = extract_centers(image)
    assert centers.count > 80  # most columns of these stripes are wider than theta_w
    profile = image[:, centers.columns].astype(np.float64)
    peak = profile.max(axis=0)
    r = np.round(centers.rows).astype(int)
    # every centre lies on the lit band of its column (at least half the column's peak)
    on_band = profile[r, np.arange(r.size)] >= 0.5 * peak
    assert on_band.mean() > 0.98
    # and the centre line is continuous where the columns are
    steps = np.abs(np.diff(centers.rows))[np.diff(centers.columns) == 1]
    assert np.median(steps) < 1.0
