"""The paper's sec. 4 findings must come out of the simulator's physics (Fig. 4, 6)."""

from __future__ import annotations

import numpy as np
import pytest

from stripescan.parts import load_part
from stripescan.sim import SimulatedRig
from stripescan.stripe import measure_asw

PLATES = ["plate_aluminum", "plate_pink_resin", "plate_stainless", "plate_black_plastic",
          "plate_matt_ceramic", "plate_brown_resin"]


def asw_gf(rig: SimulatedRig, exposure_ms: float, stage_mm: float = 30.0) -> float | None:
    """ASW by a plain Gaussian fit (6 sigma, 31-px window), every 10th column."""
    frame = rig.capture(exposure_ms, stage_mm)
    return measure_asw(frame.image, method="gf", interval=10).asw


def sweep(rig: SimulatedRig, exposures: np.ndarray) -> np.ndarray:
    return np.array([np.nan if (a := asw_gf(rig, t)) is None else a for t in exposures])


@pytest.fixture(scope="module")
def curves() -> dict[str, tuple[np.ndarray, np.ndarray]]:
    out = {}
    for name in PLATES:
        rig = SimulatedRig(load_part(name), seed=1)
        t = np.geomspace(0.05, 50.0, 40)
        out[name] = (t, sweep(rig, t))
    return out


@pytest.mark.parametrize("name", PLATES)
def test_asw_grows_monotonically_with_exposure(curves, name: str) -> None:
    t, w = curves[name]
    visible = np.isfinite(w)
    assert visible.sum() >= 8, f"{name}: stripe visible at only {visible.sum()} exposures"
    first = int(np.argmax(visible))
    assert visible[first:].all(), f"{name}: the stripe disappears again at long exposure"
    # Over the range where the fitted width is meaningful (inside the 31-px window).
    seg = w[first:]
    seg = seg[: int(np.argmax(seg > 31.0)) or seg.size]
    assert seg.size >= 6
    # Increasing from exposure to exposure, up to the frame-to-frame noise of the
    # measurement (speckle, shot noise: a few hundredths of a pixel).
    assert np.all(np.diff(seg) > -0.03), f"{name}: ASW not increasing: {np.round(seg, 2)}"
    assert seg[-1] > 2.5 * seg[0]


def _linear_r2(rig: SimulatedRig, t_lo: float, t_hi: float) -> tuple[float, np.ndarray]:
    t = np.linspace(t_lo, t_hi, 12)  # swept linearly, as in the paper's Fig. 6
    w = sweep(rig, t)
    a, b = np.polyfit(t, w, 1)
    r2 = 1.0 - np.sum((w - (a * t + b)) ** 2) / np.sum((w - w.mean()) ** 2)
    return float(r2), w


@pytest.mark.parametrize("name", [p for p in PLATES if p != "plate_black_plastic"])
def test_asw_is_close_to_linear_in_exposure(curves, name: str) -> None:
    t, w = curves[name]
    inside = np.isfinite(w) & (w >= 4.0) & (w <= 22.0)
    r2, wl = _linear_r2(SimulatedRig(load_part(name), seed=2), t[inside].min(), t[inside].max())
    assert r2 >= 0.95, f"{name}: R^2 {r2:.3f} of a line; widths {np.round(wl, 1)}"


def test_black_plastic_rises_fast_then_slows(curves) -> None:
    """Paper Fig. 6 curve (d): the slope of the first third beats the last third's."""
    t, w = curves["plate_black_plastic"]
    first = int(np.argmax(np.isfinite(w)))
    t_lin = np.linspace(t[first], 50.0, 15)
    wl = sweep(SimulatedRig(load_part("plate_black_plastic"), seed=1), t_lin)
    # The same surface as the curve that found the threshold exposure (seed 1): the
    # speckle is static on the part and its pattern is the rig seed's, so another seed
    # may not see the stripe at that exposure yet (seed 3: not until 7.5 ms).
    seen = np.flatnonzero(np.isfinite(wl))
    assert seen.size >= 12 and np.all(np.diff(seen) == 1), np.round(wl, 3)
    t_lin, wl = t_lin[seen], wl[seen]
    third = len(t_lin) // 3
    early = (wl[third] - wl[0]) / (t_lin[third] - t_lin[0])
    late = (wl[-1] - wl[-1 - third]) / (t_lin[-1] - t_lin[-1 - third])
    assert np.all(np.diff(wl) > -0.03)
    assert early > 1.3 * late, f"early slope {early:.3f} px/ms, late {late:.3f} px/ms"


def test_profiles_of_one_part_differ_widely() -> None:
    """Paper Fig. 4: at one exposure, intersection profiles of a shiny part give
    very different ASW."""
    rig = SimulatedRig(load_part("aluminum_stamped"), seed=0)
    asws = [asw_gf(rig, 2.0, y) for y in (3.0, 20.0, 30.0, 50.0)]
    assert all(a is not None for a in asws)
    vals = np.array(asws, dtype=float)
    assert vals.max() / vals.min() > 1.8, np.round(vals, 2)


def test_an_over_exposed_stripe_is_not_cut_by_the_rendered_band() -> None:
    """Only a band of rows is rendered around the stripe; it must grow with the
    exposure, or a 10x over-exposed stripe would end in a cliff at a fixed height
    (it used to stop at 21 rows on the matt plate). The lit extent keeps growing
    with the exposure and the stripe fades to 0 DN before the band ends."""
    rig = SimulatedRig(load_part("plate_matt_ceramic"), seed=3)
    extents = []
    for t in (4.0, 12.0, 24.0, 48.0):
        col = rig.capture(t, 30.0).image[:, 640].astype(int)
        lit = np.flatnonzero(col >= 70)
        extents.append(lit[-1] - lit[0] + 1)
        # Just outside the lit run the column falls off smoothly: no cliff from
        # 255 (or a bright flank) straight to 0.
        assert col[lit[0] - 1] > 0 and col[lit[-1] + 1] > 0
    assert all(a < b for a, b in zip(extents, extents[1:], strict=False)), extents
    assert extents[-1] > 60, extents
