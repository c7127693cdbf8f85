"""Exposure controllers against synthetic ASW(T) plants (paper sec. 5, 6.5)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.optimize import brentq

from stripescan.control import (
    ASW_CONTROLLERS,
    CONTROLLERS,
    AffinePlant,
    ControlConfig,
    ControlState,
    DriftingPlant,
    LinearIteration,
    Measurement,
    NoisyPlant,
    Plant,
    PowerPlant,
    SecantController,
    classify,
    make_controller,
    simulate,
)

CFG = ControlConfig()

NEAR_LINEAR: dict[str, Plant] = {
    "origin 2T": AffinePlant(0.0, 2.0),
    "2 + 1.6T": AffinePlant(2.0, 1.6),
    "3 + 0.8T": AffinePlant(3.0, 0.8),
}
ALL_PLANTS: dict[str, Plant] = {
    **NEAR_LINEAR,
    "5 + 0.5T": AffinePlant(5.0, 0.5),
    "sqrt 10T^0.5": PowerPlant(10.0, 0.5),
    "concave 6T^0.3": PowerPlant(6.0, 0.3),
}


def t_star(plant: Plant) -> float:
    """The exposure that gives the target ASW, ms."""
    return float(brentq(lambda t: plant.asw_px(t, 0) - CFG.target_px, 1e-6, 1e4))


def frames_to_band(name: str, plant: Plant, start_ms: float) -> int:
    n = simulate(make_controller(name), plant, start_ms, n_frames=20).frames_to_band()
    assert n is not None
    return n


# -- convergence -------------------------------------------------------------------


@pytest.mark.parametrize("plant", NEAR_LINEAR.values(), ids=NEAR_LINEAR.keys())
@pytest.mark.parametrize("factor", [10.0, 0.1], ids=["10x long", "10x short"])
def test_linear_iteration_reaches_band_within_four_frames(plant: Plant, factor: float) -> None:
    assert frames_to_band("linear", plant, t_star(plant) * factor) <= 4


def test_linear_iteration_is_eq_13() -> None:
    ctl = LinearIteration()
    state, nxt = ctl.step(ctl.initial_state(2.0), Measurement(asw_px=4.0, exposure_ms=2.0))
    assert nxt == pytest.approx(10.0 / 4.0 * 2.0)
    assert state.action == "iterate" and state.iterations == 1 and state.exposure_ms == nxt
    # In band the paper stops iterating: the exposure is kept.
    state, nxt = ctl.step(state, Measurement(asw_px=11.5, exposure_ms=5.0))
    assert nxt == 5.0 and state.in_band and state.action == "hold" and state.iterations == 0


def test_secant_is_never_slower_and_faster_on_average() -> None:
    """Never slower where ASW(T) has an intercept or bends (every physical stripe:
    a just-visible stripe is a few pixels wide); on a curve through the origin, where
    the prior intercept misleads the first step, at most one frame slower."""
    linear, secant = [], []
    for name, plant in ALL_PLANTS.items():
        for factor in (10.0, 0.1, 3.0, 0.3):
            start = t_star(plant) * factor
            lin = frames_to_band("linear", plant, start)
            sec = frames_to_band("secant", plant, start)
            linear.append(lin)
            secant.append(sec)
            assert sec <= lin + (1 if name.startswith("origin") else 0), (name, factor)
    assert np.mean(secant) < np.mean(linear)


def test_secant_lands_on_target_on_an_affine_plant() -> None:
    """Two informative frames fix a and b of ASW = a + b T: the third is on C_set."""
    plant = AffinePlant(3.0, 0.8)
    trace = simulate(SecantController(), plant, t_star(plant) / 10, n_frames=4)
    assert trace.actions[:2] == ("iterate", "secant")
    assert trace.asw_px[2] == pytest.approx(10.0, abs=1e-9)
    assert trace.frames_to_band() == 3
    assert simulate(LinearIteration(), plant, t_star(plant) / 10, n_frames=4).frames_to_band() == 4


def test_noisy_plants_secant_faster_on_average() -> None:
    linear, secant = [], []
    for plant in (AffinePlant(2.0, 1.6), AffinePlant(3.0, 0.8), PowerPlant(10.0, 0.5)):
        for seed in range(8):
            noisy = NoisyPlant(plant, sigma_px=0.3, seed=seed)
            for factor in (10.0, 0.1):
                start = t_star(plant) * factor
                linear.append(frames_to_band("linear", noisy, start))
                secant.append(frames_to_band("secant", noisy, start))
    assert np.mean(secant) < np.mean(linear)


def test_offset_plant_fewer_invalid_frames() -> None:
    plant = AffinePlant(3.0, 0.8)
    for factor in (10.0, 0.1):
        runs = {name: simulate(make_controller(name), plant, t_star(plant) * factor, n_frames=50)
                for name in ASW_CONTROLLERS}
        assert runs["secant"].invalid_fraction() <= runs["linear"].invalid_fraction()
    start = t_star(plant) / 10
    assert (simulate(SecantController(), plant, start, n_frames=50).invalid_fraction()
            < simulate(LinearIteration(), plant, start, n_frames=50).invalid_fraction())


@pytest.mark.parametrize(
    "plant",
    [DriftingPlant(3.0, 0.8), DriftingPlant(2.0, 1.6, log_amplitude=0.8, period_frames=40),
     NoisyPlant(DriftingPlant(5.0, 0.5, log_amplitude=0.6, period_frames=30), 0.3, seed=3)],
    ids=["slow drift", "fast drift", "noisy drift"],
)
def test_drifting_plant_secant_fewer_invalid_frames(plant: Plant) -> None:
    r_in = {name: simulate(make_controller(name), plant, 8.0, n_frames=300).invalid_fraction()
            for name in ASW_CONTROLLERS}
    assert r_in["linear"] > 0.05  # the held exposure drifts out of band, again and again
    assert r_in["secant"] < 0.5 * r_in["linear"]


# -- recovery, clamping, the cap Q ---------------------------------------------------------


@pytest.mark.parametrize("name", ASW_CONTROLLERS)
def test_unmeasurable_frame_steps_up(name: str) -> None:
    ctl = make_controller(name)
    state, nxt = ctl.step(ctl.initial_state(1.0), Measurement(asw_px=None, exposure_ms=1.0))
    assert nxt == pytest.approx(CFG.recover_up_factor) and state.action == "recover_up"


@pytest.mark.parametrize("name", ASW_CONTROLLERS)
@pytest.mark.parametrize("asw", [0.0, -3.0, math.nan, math.inf])
def test_meaningless_width_is_unmeasurable_never_a_division(name: str, asw: float) -> None:
    ctl = make_controller(name)
    state, nxt = ctl.step(ctl.initial_state(1.0), Measurement(asw_px=asw, exposure_ms=1.0))
    assert nxt == pytest.approx(4.0) and state.action == "recover_up"


@pytest.mark.parametrize("name", ASW_CONTROLLERS)
def test_saturated_or_too_wide_frame_steps_down(name: str) -> None:
    ctl = make_controller(name)
    s0 = ctl.initial_state(20.0)
    # No width, all saturated.
    state, nxt = ctl.step(s0, Measurement(asw_px=None, exposure_ms=20.0, saturated_fraction=1.0))
    assert nxt == pytest.approx(5.0) and state.action == "recover_down"
    # Too wide: at least the recovery factor down, more when eq. 13 asks for more.
    _, nxt = ctl.step(s0, Measurement(asw_px=30.0, exposure_ms=20.0))
    assert nxt == pytest.approx(5.0)
    _, nxt = ctl.step(s0, Measurement(asw_px=31.0, exposure_ms=20.0, saturated_fraction=0.95))
    assert nxt == pytest.approx(5.0)
    # Saturated but in band: a valid frame.
    state, _ = ctl.step(s0, Measurement(asw_px=10.0, exposure_ms=20.0, saturated_fraction=1.0))
    assert state.in_band


def test_secant_steps_on_the_wide_window_width_of_a_bright_frame() -> None:
    """A frame at the BPNN's 31 px ceiling that carries the wide-window GF width:
    the secant takes a secant step on it (prior intercept 3 px), the paper's
    linear iteration ignores it and recovers by its factor."""
    m = Measurement(asw_px=30.5, exposure_ms=20.0, saturated_fraction=1.0, wide_asw_px=73.0)
    state, nxt = make_controller("secant").step(make_controller("secant").initial_state(20.0), m)
    assert nxt == pytest.approx(20.0 * (10.0 - 3.0) / (73.0 - 3.0))
    assert state.action == "iterate" and state.previous == (20.0, 73.0)
    lin = make_controller("linear")
    state, nxt = lin.step(lin.initial_state(20.0), m)
    assert nxt == pytest.approx(5.0) and state.action == "recover_down"
    # A wide width that is no wider than the band is not trusted: recovery.
    sec = make_controller("secant")
    odd = dataclasses.replace(m, wide_asw_px=11.0)
    state, nxt = sec.step(sec.initial_state(20.0), odd)
    assert nxt == pytest.approx(5.0) and state.action == "recover_down"


def test_classify() -> None:
    assert classify(Measurement(None, 1.0), CFG) == "dark"
    assert classify(Measurement(None, 1.0, 0.95), CFG) == "bright"
    assert classify(Measurement(8.0, 1.0), CFG) == "in_band"
    assert classify(Measurement(12.0, 1.0), CFG) == "in_band"
    assert classify(Measurement(7.9, 1.0), CFG) == "out_of_band"
    assert classify(Measurement(20.0, 1.0), CFG) == "out_of_band"
    # Saturated with a measured width: the width still says how far off it is.
    assert classify(Measurement(20.0, 1.0, 0.9), CFG) == "out_of_band"
    assert classify(Measurement(25.5, 1.0), CFG) == "bright"


@pytest.mark.parametrize("name", ASW_CONTROLLERS)
def test_exposure_is_clamped_to_the_camera_limits(name: str) -> None:
    cfg = ControlConfig(exposure_limits_ms=(0.1, 20.0))
    ctl = make_controller(name, cfg)
    assert ctl.initial_state(100.0).exposure_ms == 20.0
    assert ctl.initial_state(0.001).exposure_ms == 0.1
    _, nxt = ctl.step(ctl.initial_state(10.0), Measurement(asw_px=None, exposure_ms=10.0))
    assert nxt == 20.0
    _, nxt = ctl.step(ctl.initial_state(20.0), Measurement(asw_px=None, exposure_ms=20.0))
    assert nxt == 20.0
    _, nxt = ctl.step(ctl.initial_state(0.2), Measurement(asw_px=20.0, exposure_ms=0.2))
    assert nxt == 0.1
    # A dark part at the longest exposure never leaves the limits.
    trace = simulate(ctl, AffinePlant(0.0, 0.01), 1.0, n_frames=12)
    assert trace.exposure_ms.max() == 20.0 and trace.frames_to_band() is None


@pytest.mark.parametrize("name", ASW_CONTROLLERS)
def test_cap_q_holds_one_frame_then_restarts(name: str) -> None:
    cfg = ControlConfig(max_iterations=3)
    ctl = make_controller(name, cfg)
    state = ctl.initial_state(1.0)
    actions, exposures = [], []
    t = 1.0
    for _ in range(8):  # a stripe that stays far too narrow, whatever the exposure
        state, nxt = ctl.step(state, Measurement(asw_px=2.0, exposure_ms=t))
        actions.append(state.action)
        exposures.append((t, nxt))
        t = nxt
    assert [a == "cap_hold" for a in actions] == [False, False, False, True,
                                                  False, False, False, True]
    held_in, held_out = exposures[3]
    assert held_out == held_in
    assert state.iterations == 0


# -- purity and the registry ---------------------------------------------------------------


@pytest.mark.parametrize("name", ASW_CONTROLLERS)
def test_step_is_pure(name: str) -> None:
    ctl = make_controller(name)
    state = ControlState(exposure_ms=3.0, iterations=2, previous=(2.0, 6.0), offset_px=1.5)
    snapshot = dataclasses.replace(state)
    m = Measurement(asw_px=7.0, exposure_ms=3.0)
    first = ctl.step(state, m)
    second = ctl.step(state, m)
    assert first == second
    assert state == snapshot
    with pytest.raises(dataclasses.FrozenInstanceError):
        state.exposure_ms = 1.0  # type: ignore[misc]


def test_secant_falls_back_to_linear_on_a_falling_slope() -> None:
    ctl = SecantController()
    state = ControlState(exposure_ms=3.0, previous=(2.0, 9.0), offset_px=2.0)
    new, nxt = ctl.step(state, Measurement(asw_px=6.0, exposure_ms=3.0))  # ASW fell as T rose
    # The slope is not trusted: the intercept falls back to the prior.
    assert new.offset_px == ctl.config.prior_offset_px and new.action == "secant"
    a = ctl.config.prior_offset_px
    assert nxt == pytest.approx(3.0 * (10.0 - a) / (6.0 - a))


def test_secant_corrects_in_band_and_holds_near_the_target() -> None:
    ctl = SecantController()
    state, nxt = ctl.step(ctl.initial_state(4.0), Measurement(asw_px=11.5, exposure_ms=4.0))
    a = ctl.config.prior_offset_px
    assert state.in_band and state.action == "correct" and 4.0 * (10 - a) / (11.5 - a) < nxt < 4.0
    state, nxt = ctl.step(ctl.initial_state(4.0), Measurement(asw_px=10.1, exposure_ms=4.0))
    assert state.action == "hold" and nxt == 4.0


def test_registry() -> None:
    assert set(CONTROLLERS) == {"linear", "secant", "intensity", "clip_share", "well_exposed"}
    assert ASW_CONTROLLERS == ("linear", "secant")
    assert isinstance(make_controller(), LinearIteration)  # the paper's method is the default
    assert isinstance(make_controller("secant"), SecantController)
    cfg = ControlConfig(target_px=9.0)
    assert make_controller("linear", cfg).config is cfg
    with pytest.raises(ValueError, match="unknown controller 'pid'; choose one of clip_share, intensity, linear, secant"):
        make_controller("pid")


def test_config_and_measurement_validation() -> None:
    with pytest.raises(ValueError, match="need 0 < band_px"):
        ControlConfig(target_px=13.0)
    with pytest.raises(ValueError, match="exposure_limits_ms"):
        ControlConfig(exposure_limits_ms=(5.0, 1.0))
    with pytest.raises(ValueError, match="max_iterations must be at least 1"):
        ControlConfig(max_iterations=0)
    with pytest.raises(ValueError, match="must be greater than 1"):
        ControlConfig(recover_up_factor=1.0)
    ctl = LinearIteration()
    with pytest.raises(ValueError, match="measurement.exposure_ms must be positive and finite"):
        ctl.step(ctl.initial_state(1.0), Measurement(asw_px=10.0, exposure_ms=0.0))
    with pytest.raises(ValueError, match="exposure_ms must be positive and finite"):
        ctl.initial_state(-1.0)
