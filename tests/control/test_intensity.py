"""The intensity auto-exposure baseline against hand computations."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from stripescan.control import (
    ControlConfig,
    IntensityController,
    Measurement,
    make_controller,
    peak_statistics,
)


def peaks(lit: int, value: float, width: int = 100) -> np.ndarray:
    """``lit`` columns at ``value`` DN, the rest at 5 DN (dark)."""
    out = np.full(width, 5, dtype=np.uint8)
    out[:lit] = value
    return out


def test_multiplicative_damped_step_matches_a_hand_computation() -> None:
    # 50 spots: peaks 101..150 DN; 90th percentile by linear interpolation = 145.1 DN.
    p = np.full(100, 3, dtype=np.uint8)
    p[:50] = np.arange(101, 151)
    cfg = ControlConfig(peak_percentile=90.0)
    fraction, p90 = peak_statistics(p, cfg)
    assert fraction == 0.5
    assert p90 == pytest.approx(101 + 0.9 * 49)
    ctl = make_controller("intensity", cfg)
    state, nxt = ctl.step(ctl.initial_state(2.0), Measurement(None, 2.0, column_peaks_dn=p))
    assert nxt == pytest.approx(2.0 * (220.0 / 145.1) ** 0.8)
    assert state.action == "iterate" and not state.in_band


def test_too_few_spots_steps_up_clipped_steps_down_near_target_holds() -> None:
    ctl = IntensityController()
    s0 = ctl.initial_state(1.0)
    # 19 % spots (< 20 %): up, whatever their brightness, by at most x2 (the recovery
    # factor 4 of the ASW controllers cycled between dark and saturated, issue 23).
    state, nxt = ctl.step(s0, Measurement(None, 1.0, column_peaks_dn=peaks(19, 250)))
    assert nxt == pytest.approx(2.0) and state.action == "recover_up"
    # p90 clipped at 255: halve.
    state, nxt = ctl.step(s0, Measurement(None, 1.0, column_peaks_dn=peaks(60, 255)))
    assert nxt == pytest.approx(0.5) and state.action == "recover_down"
    # within 10 DN of 220: hold, and the frame is "in target".
    state, nxt = ctl.step(s0, Measurement(12.0, 1.0, column_peaks_dn=peaks(60, 229)))
    assert nxt == 1.0 and state.action == "hold" and state.in_band
    # 231 DN, just outside the tolerance: a damped step down.
    _, nxt = ctl.step(s0, Measurement(None, 1.0, column_peaks_dn=peaks(60, 231)))
    assert nxt == pytest.approx((220 / 231) ** 0.8)


def test_the_asw_does_not_steer_it_and_its_limits_hold() -> None:
    cfg = ControlConfig(exposure_limits_ms=(0.1, 20.0), target_dn=200.0, intensity_gain=1.0)
    ctl = make_controller("intensity", cfg)
    assert not ctl.selects_by_band and not ctl.uses_wide_asw
    p = peaks(80, 100)
    a = ctl.step(ctl.initial_state(4.0), Measurement(3.0, 4.0, column_peaks_dn=p))
    b = ctl.step(ctl.initial_state(4.0), Measurement(20.0, 4.0, column_peaks_dn=p))
    assert a == b and a[1] == pytest.approx(8.0)  # 4 ms * 200 / 100, undamped
    assert ctl.step(ctl.initial_state(20.0), Measurement(None, 20.0, column_peaks_dn=p))[1] == 20.0
    few = dataclasses.replace(cfg, intensity_max_step=1.5)  # at most a factor 1.5 per frame
    capped = make_controller("intensity", few)
    assert capped.step(capped.initial_state(1.0), Measurement(None, 1.0, column_peaks_dn=p))[1] \
        == pytest.approx(1.5)
    with pytest.raises(ValueError, match="needs the frame's column peaks"):
        ctl.step(ctl.initial_state(1.0), Measurement(10.0, 1.0))


def test_step_is_pure_and_config_is_checked() -> None:
    ctl = IntensityController()
    state = ctl.initial_state(3.0)
    m = Measurement(None, 3.0, column_peaks_dn=peaks(50, 150))
    assert ctl.step(state, m) == ctl.step(state, m)
    with pytest.raises(dataclasses.FrozenInstanceError):
        state.exposure_ms = 1.0  # type: ignore[misc]
    with pytest.raises(ValueError, match="spot_threshold_dn < target_dn"):
        ControlConfig(target_dn=260.0)
    with pytest.raises(ValueError, match="intensity_gain"):
        ControlConfig(intensity_gain=0.0)


def test_a_part_between_dark_and_saturated_converges_instead_of_cycling() -> None:
    """Frames that are too dark below 1.6 ms and saturated above it (a part brighter
    than the sensor's range): every reversal halves the step in log exposure, so the
    exposures close in on 1.6 ms; fixed x4 / x0.5 steps alternated forever."""
    ctl = make_controller("intensity", ControlConfig(target_dn=220.0))
    edge = 1.6
    state, t = ctl.initial_state(1.0), 1.0
    seen = [t]
    for _ in range(30):
        p = peaks(10, 200) if t < edge else peaks(60, 255)  # too few spots / clipped
        state, t = ctl.step(state, Measurement(None, seen[-1], column_peaks_dn=p))
        seen.append(t)
    # The hand-computed start: x2 up, then the reversal at most half of ln 2 down,
    # then a quarter up again.
    assert seen[1:4] == pytest.approx([2.0, 2.0 / 2**0.5, 2.0 / 2**0.5 * 2**0.25])
    ratios = np.exp(np.abs(np.diff(np.log(seen))))
    assert ratios.max() <= 2.0 + 1e-9
    assert abs(np.log(seen[-1] / edge)) < 0.02  # within 2 % of the edge
