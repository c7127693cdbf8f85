"""The clip_share controller against hand computations (control/clipshare.py)."""

from __future__ import annotations

import numpy as np
import pytest

from stripescan.control import (
    ClipShareController,
    ControlConfig,
    Measurement,
    clip_statistics,
    make_controller,
)


def frame_peaks(values: list[float], dark: int, dark_dn: float = 5.0) -> np.ndarray:
    """Columns at ``values`` DN and ``dark`` more at ``dark_dn`` (unlit)."""
    return np.array(values + [dark_dn] * dark, dtype=np.uint8)


def test_statistics_are_lit_share_clipped_share_and_the_quantile() -> None:
    # 100 lit columns 101..200 DN, 5 of them raised to 255, and 100 dark ones.
    lit = list(np.arange(101, 201, dtype=float))
    lit[-5:] = [255.0] * 5
    share, clipped, q = clip_statistics(frame_peaks(lit, 100), ControlConfig(clip_share=0.05))
    assert share == pytest.approx(0.5) and clipped == pytest.approx(0.05)
    assert q == pytest.approx(np.quantile(np.array(lit), 0.95))
    assert clip_statistics(frame_peaks([], 50), ControlConfig()) == (0.0, 0.0, None)


def test_the_quantile_is_brought_to_the_clip_level_in_bounded_steps() -> None:
    ctl = make_controller("clip_share", ControlConfig(clip_share=0.05))
    assert isinstance(ctl, ClipShareController) and not ctl.selects_by_band
    s0 = ctl.initial_state(1.0)
    # No column clipped, the 95 % quantile at 204 DN: T ((255 + 37) / (204 + 37)) ** 0.8
    # (gray + 37 DN grows in proportion to the exposure: the default offset).
    peaks = frame_peaks([204.0] * 60, 40)
    state, nxt = ctl.step(s0, Measurement(9.0, 1.0, column_peaks_dn=peaks))
    assert nxt == pytest.approx((292 / 241) ** 0.8) and state.action == "iterate"
    # Far too dark for the clip (quantile 80 DN): the step is x2 at most.
    _, nxt = ctl.step(s0, Measurement(6.0, 1.0, column_peaks_dn=frame_peaks([80.0] * 60, 40)))
    assert nxt == pytest.approx(2.0)
    # 20 % of the lit columns clipped, 5 % allowed: 0.05 / 0.2 = x0.25, bounded to x0.5.
    state, nxt = ctl.step(s0, Measurement(9.0, 1.0, column_peaks_dn=frame_peaks(
        [255.0] * 12 + [200.0] * 48, 40)))
    assert nxt == pytest.approx(0.5) and state.action == "recover_down"
    # 6 % clipped: 0.05 / 0.06 down.
    _, nxt = ctl.step(s0, Measurement(9.0, 1.0, column_peaks_dn=frame_peaks(
        [255.0] * 6 + [200.0] * 94, 0)))
    assert nxt == pytest.approx(0.05 / 0.06)
    # The quantile within 10 DN of the clip, no more than 5 % clipped: hold.
    state, nxt = ctl.step(s0, Measurement(9.0, 1.0, column_peaks_dn=frame_peaks(
        [250.0] * 60, 40)))
    assert nxt == 1.0 and state.action == "hold"
    # Too few columns lit (10 of 100): up, x2 at most.
    state, nxt = ctl.step(s0, Measurement(None, 1.0, column_peaks_dn=frame_peaks([150.0] * 10, 90)))
    assert nxt == pytest.approx(2.0) and state.action == "recover_up"


def test_the_width_guard_steps_down_a_stripe_wider_than_the_band() -> None:
    """Every lit column clipped by no more than 5 % can still bloom: a 15 px stripe over
    a band ending at 12 px is stepped down by 12 / 15, never up."""
    ctl = make_controller("clip_share", ControlConfig(band_px=(8.0, 12.0), clip_share=0.05))
    s0 = ctl.initial_state(2.0)
    peaks = frame_peaks([204.0] * 60, 40)  # alone, a step up
    state, nxt = ctl.step(s0, Measurement(15.0, 2.0, column_peaks_dn=peaks))
    assert nxt == pytest.approx(2.0 * 12.0 / 15.0) and state.action == "recover_down"
    _, nxt = ctl.step(s0, Measurement(11.0, 2.0, column_peaks_dn=peaks))
    assert nxt > 2.0  # inside the band: the quantile decides


def test_config_is_checked_and_peaks_are_needed() -> None:
    with pytest.raises(ValueError, match="clip_share must be in"):
        ControlConfig(clip_share=0.0)
    assert ControlConfig().clip_share == 0.15  # chosen on seeds 200 and 201 (docs/control.md)
    ctl = ClipShareController()
    with pytest.raises(ValueError, match="needs the frame's column peaks"):
        ctl.step(ctl.initial_state(1.0), Measurement(10.0, 1.0))


@pytest.mark.parametrize("offset", [37.0, 0.0, -3.0])
def test_one_undamped_step_brings_a_linear_sensors_quantile_to_the_clip(offset: float) -> None:
    """Columns whose gray is a_c t - offset (a sensor of that offset): at 1 ms the 85 %
    quantile sits at 120 DN; undamped (gain 1), the next exposure puts it at 255 DN."""
    cfg = ControlConfig(clip_share=0.15, intensity_gain=1.0, intensity_max_step=4.0,
                        offset_dn=offset)
    slopes = np.linspace(80.0, 180.0, 101) + offset  # DN per ms, gray = a t - offset
    peaks = slopes * 1.0 - offset
    q = float(np.quantile(peaks, 0.85))
    _, nxt = ClipShareController(cfg).step(
        ClipShareController(cfg).initial_state(1.0),
        Measurement(9.0, 1.0, column_peaks_dn=np.round(peaks).astype(np.uint8)))
    a_q = q + offset  # the quantile column's slope
    assert a_q * nxt - offset == pytest.approx(255.0, abs=1.5)
    # the raw peak's ratio (the first version) over-steps on a clamped sensor
    if offset > 0:
        assert a_q * (255.0 / q) - offset > 270.0
