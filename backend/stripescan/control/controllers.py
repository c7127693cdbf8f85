"""Exposure controllers: the paper's linear iteration (eq. 13) and a secant controller.

(The intensity auto-exposure baseline is in :mod:`stripescan.control.intensity`, the
registry of all of them in :mod:`stripescan.control.registry`.)

A controller is a pure step ``step(state, measurement) -> (state, next_exposure_ms)``
over frozen dataclasses: the scan loop keeps the state, captures the next frame at
``next_exposure_ms`` and measures its average stripe width (ASW).

Every frame is classified first, the same way for all controllers:

- in band: a measured ASW within ``band_px`` (an effective image, paper sec. 6.5);
- dark: no ASW (no effective column) and the frame is not saturated: the stripe is
  under-exposed or absent, so the exposure steps up by ``recover_up_factor``;
- bright: no ASW on a saturated frame, or an ASW wider than ``too_wide_px``
  (theta_w): the width is no longer a trustworthy measure (the BPNN's output tops
  out at n = 31 px), so the exposure steps down by at least ``recover_down_factor``
  (more if eq. 13 asks for more). A saturated frame whose ASW is measured is not
  "bright": in band, a stripe is already saturated at its top (paper sec. 6.2,
  Fig. 3b), and the width still tells how far off the exposure is;
- out of band: any other measured ASW; the controller iterates.

An ASW that is not finite or not positive counts as no ASW, so no step divides by
zero. Every exposure a controller asks for is clamped to ``exposure_limits_ms``.

The cap Q (``max_iterations``): after Q out-of-band frames in a row that were each
answered with a new exposure, the next out-of-band frame is answered by holding its
exposure (action ``"cap_hold"``) and the count restarts. The scan loop can count
these holds as frames on which the iteration did not converge.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Literal, Protocol

import numpy as np
import numpy.typing as npt

ControllerName = Literal["linear", "secant", "intensity", "clip_share", "well_exposed"]
Action = Literal["start", "hold", "correct", "iterate", "secant", "recover_up", "recover_down",
                 "cap_hold"]
FrameKind = Literal["in_band", "out_of_band", "dark", "bright"]


DEFAULT_TARGET_PX = 10.0
"""The paper's set point C_set, px (sec. 5)."""

DEFAULT_BAND_PX: tuple[float, float] = (8.0, 12.0)
"""The paper's band of a valid frame, px (sec. 5): ASW within it is an effective image."""


@dataclass(frozen=True)
class ControlConfig:
    """Settings shared by the controllers.

    Attributes:
        target_px: C_set, the ideal ASW, px (paper sec. 6.2: 10).
        band_px: (C_min, C_max), the required ASW range, px (paper: 8 to 12).
        exposure_limits_ms: the camera's (shortest, longest) exposure, ms.
        max_iterations: Q, out-of-band iterations in a row before one held frame.
        recover_up_factor: exposure step up on a dark frame (no ASW).
        recover_down_factor: the least exposure step down on a bright frame.
        too_wide_px: an ASW above this is "too wide" (theta_w = 25 px).
        saturated_fraction_max: a frame with at least this fraction of saturated
            columns is "essentially all saturated".
        in_band_gain: secant only: fraction (in log exposure) of the correction
            toward C_set it makes while in band; 0 holds like the paper.
        deadband_px: secant only: no in-band correction within this of C_set, px.
        max_step_ratio: secant only: the largest factor one out-of-band step may
            change the exposure by (up or down).
        min_step_rel: secant only: two frames whose exposures differ by less than
            this fraction give no slope.
        min_delta_asw_px: secant only: two frames whose ASWs differ by less than
            this give no slope, px.
        min_elasticity: secant only: a slope with (dC/dT) * T / C below this is
            too flat to trust.
        offset_max_frac: secant only: the intercept used is at most this fraction
            of min(C_set, C(q)), so a step stays finite and positive.
        prior_offset_px: secant only: the intercept a of ASW ~ a + b T assumed
            before two frames have measured it, px. A stripe that has just become
            visible is a few pixels wide, not zero (the measured curves of
            docs/physics.md cross T = 0 at 3 to 4 px), so 3 px is a safe prior.
        target_dn: intensity only: the gray level the high percentile of the
            column peaks is held at, DN.
        peak_percentile: intensity only: which percentile of the lit columns'
            peaks is held at ``target_dn`` (50, the median: chosen by a sweep of 25, 50
            and 75 at 160, 220 and 250 DN on the four sample parts, seed 100; a
            camera's usual "high percentile", 90, covered 59-63 % of aluminum_stamped
            and the median 88 %, docs/control.md).
        spot_threshold_dn: intensity only: a column is a spot when its peak
            reaches this, DN (theta_g of the centre extraction: 70).
        min_spot_fraction: intensity only: below this share of the columns
            being spots the exposure steps up by ``recover_up_factor``.
        intensity_gain: intensity only: the damping, the exponent of the step
            ``(target_dn / p) ** intensity_gain`` (1: one full multiplicative step).
        tolerance_dn: intensity only: no correction while the percentile is
            within this of ``target_dn``, DN.
        saturated_step: intensity only: the exposure factor when the percentile
            is clipped at ``saturation_dn`` (how far over is unknown).
        saturation_dn: intensity only: the sensor's clipping level, DN.
        intensity_max_step: intensity only: the largest factor one step may change
            the exposure by (up or down); a step that reverses the last one is at
            most half of it in log exposure, so the run cannot cycle between a dark
            and a saturated exposure (issue 23: x4 up / x0.5 down cycled on
            aluminum_stamped).
        clip_share: clip_share only: the share of the lit columns it lets reach the
            clip level (``saturation_dn``); it also reads ``spot_threshold_dn``,
            ``min_spot_fraction``, ``recover_up_factor``, ``intensity_gain``,
            ``tolerance_dn``, ``intensity_max_step`` and the band's top (its width
            guard), :mod:`stripescan.control.clipshare`.
        offset_dn: the sensor's offset at which gray is proportional to exposure (a
            lit column's peak plus it grows in proportion, the sensor profile's
            ``offset_dn``), DN: clip_share and well_exposed scale ``peak + offset_dn``.
        dark_dn: the sensor's dark level (the profile's ``dark_dn``), DN: a column at
            it tells nothing of its signal.
    """

    target_px: float = DEFAULT_TARGET_PX
    band_px: tuple[float, float] = DEFAULT_BAND_PX
    exposure_limits_ms: tuple[float, float] = (0.05, 50.0)
    max_iterations: int = 5
    recover_up_factor: float = 4.0
    recover_down_factor: float = 4.0
    too_wide_px: float = 25.0
    saturated_fraction_max: float = 0.9
    in_band_gain: float = 0.85
    deadband_px: float = 0.25
    max_step_ratio: float = 16.0
    min_step_rel: float = 0.1
    min_delta_asw_px: float = 0.5
    min_elasticity: float = 0.05
    offset_max_frac: float = 0.7
    prior_offset_px: float = 3.0
    target_dn: float = 220.0
    peak_percentile: float = 50.0
    spot_threshold_dn: float = 70.0
    min_spot_fraction: float = 0.2
    intensity_gain: float = 0.8
    tolerance_dn: float = 10.0
    saturated_step: float = 0.5
    saturation_dn: float = 255.0
    intensity_max_step: float = 2.0
    clip_share: float = 0.15
    offset_dn: float = 37.0
    dark_dn: float = 3.0

    def __post_init__(self) -> None:
        lo, hi = self.band_px
        if not 0 < lo < self.target_px < hi:
            raise ValueError(f"need 0 < band_px[0] < target_px < band_px[1], got "
                             f"{self.band_px} and {self.target_px}")
        t_lo, t_hi = self.exposure_limits_ms
        if not 0 < t_lo < t_hi:
            raise ValueError(f"need 0 < exposure_limits_ms[0] < [1], got {self.exposure_limits_ms}")
        if self.max_iterations < 1:
            raise ValueError(f"max_iterations must be at least 1, got {self.max_iterations}")
        if not (self.recover_up_factor > 1 and self.recover_down_factor > 1
                and self.max_step_ratio > 1):
            raise ValueError("recover_up_factor, recover_down_factor and max_step_ratio "
                             "must be greater than 1")
        if self.too_wide_px <= hi:
            raise ValueError(f"too_wide_px must be above the band, got {self.too_wide_px}")
        if not 0 <= self.in_band_gain <= 1:
            raise ValueError(f"in_band_gain must be in [0, 1], got {self.in_band_gain}")
        if not 0 <= self.prior_offset_px < self.band_px[0]:
            raise ValueError(f"prior_offset_px must be in [0, band_px[0]), got {self.prior_offset_px}")
        if not 0 < self.offset_max_frac < 1:
            raise ValueError(f"offset_max_frac must be in (0, 1), got {self.offset_max_frac}")
        self._check_intensity()

    def _check_intensity(self) -> None:
        if not 0 < self.spot_threshold_dn < self.target_dn < self.saturation_dn:
            raise ValueError(f"need 0 < spot_threshold_dn < target_dn < saturation_dn, got "
                             f"{self.spot_threshold_dn}, {self.target_dn}, {self.saturation_dn}")
        if not 0 < self.peak_percentile <= 100 or not 0 <= self.min_spot_fraction <= 1:
            raise ValueError("peak_percentile must be in (0, 100] and min_spot_fraction in [0, 1]")
        if not 0 < self.intensity_gain <= 1 or not 0 < self.saturated_step < 1:
            raise ValueError("intensity_gain must be in (0, 1] and saturated_step in (0, 1)")
        if self.tolerance_dn < 0:
            raise ValueError(f"tolerance_dn must not be negative, got {self.tolerance_dn}")
        if not (0 <= self.dark_dn < self.spot_threshold_dn
                and -self.spot_threshold_dn < self.offset_dn < self.saturation_dn):
            raise ValueError(f"need 0 <= dark_dn < spot_threshold_dn and -spot_threshold_dn < "
                             f"offset_dn < saturation_dn, got {self.dark_dn}, {self.offset_dn}")
        if not 0 < self.clip_share < 1 or not self.intensity_max_step > 1:
            raise ValueError(f"clip_share must be in (0, 1) and intensity_max_step above 1, "
                             f"got {self.clip_share} and {self.intensity_max_step}")


@dataclass(frozen=True)
class Measurement:
    """What the controller learns from one frame.

    Attributes:
        asw_px: the frame's ASW, px; None when no column was effective.
        exposure_ms: the exposure the frame was taken with, ms.
        saturated_fraction: fraction of the stripe's columns whose peak is
            saturated, 0 to 1.
        wide_asw_px: the ASW by GF on a window that holds the whole stripe
            (:func:`stripescan.stripe.measure_wide_asw`), px; measured only for
            "bright" frames, whose ``asw_px`` tops out near 31 px; else None.
        column_peaks_dn: (W,) uint8 the brightest gray of every image column, DN;
            what the intensity controller reads (None: not measured).
    """

    asw_px: float | None
    exposure_ms: float
    saturated_fraction: float = 0.0
    wide_asw_px: float | None = None
    column_peaks_dn: npt.NDArray[np.uint8] | None = field(default=None, compare=False,
                                                           repr=False)


@dataclass(frozen=True)
class ControlState:
    """A controller's memory between frames.

    Attributes:
        exposure_ms: the exposure asked for the next frame, ms.
        iterations: out-of-band frames in a row answered with a new exposure.
        in_band: whether the last frame was in band (a valid, effective image).
        action: what the last step did (``"start"`` before the first frame).
        previous: secant only: (exposure_ms, asw_px) of the last frame when it
            was a trustworthy measurement, else None.
        offset_px: secant only: the estimated intercept a of ASW ~ a + b T, px.
        log_step: intensity only: ln of the factor of the last step (0: held or none).
    """

    exposure_ms: float
    iterations: int = 0
    in_band: bool = False
    action: Action = "start"
    previous: tuple[float, float] | None = None
    offset_px: float = 0.0
    log_step: float = 0.0


class Controller(Protocol):
    """An exposure controller: a pure step over frozen state."""

    @property
    def config(self) -> ControlConfig: ...

    @property
    def uses_wide_asw(self) -> bool:
        """Whether :meth:`step` reads ``Measurement.wide_asw_px`` (the scan loop
        measures it only then: a GF of a few ms on each bright frame)."""
        ...

    @property
    def selects_by_band(self) -> bool:
        """Whether only frames with their ASW in the band give points (the ASW
        controllers, paper sec. 6.5); False: every frame with centres does."""
        ...

    def initial_state(self, exposure_ms: float) -> ControlState:
        """The state before the first frame, which is taken at ``exposure_ms``."""
        ...

    def step(self, state: ControlState, measurement: Measurement) -> tuple[ControlState, float]:
        """Learn from one frame; return the new state and the next exposure, ms."""
        ...


# -- shared rules -----------------------------------------------------------------


def classify(measurement: Measurement, config: ControlConfig) -> FrameKind:
    """Which of in_band, out_of_band, dark or bright a frame is (see the module doc)."""
    asw = measurement.asw_px
    saturated = measurement.saturated_fraction >= config.saturated_fraction_max
    if asw is None or not math.isfinite(asw) or asw <= 0:
        return "bright" if saturated else "dark"
    lo, hi = config.band_px
    if lo <= asw <= hi:
        return "in_band"
    if asw > config.too_wide_px:
        return "bright"
    return "out_of_band"


def in_band(asw_px: float | None, config: ControlConfig) -> bool:
    """Whether an ASW lies in the required range (a valid frame, paper sec. 6.5)."""
    return asw_px is not None and config.band_px[0] <= asw_px <= config.band_px[1]


def clamp_exposure(exposure_ms: float, config: ControlConfig) -> float:
    """An exposure clamped to the camera's limits, ms."""
    lo, hi = config.exposure_limits_ms
    return min(max(exposure_ms, lo), hi)


def _exposure(measurement: Measurement) -> float:
    t = measurement.exposure_ms
    if not (math.isfinite(t) and t > 0):
        raise ValueError(f"measurement.exposure_ms must be positive and finite, got {t}")
    return t


def _recover(kind: FrameKind, measurement: Measurement, config: ControlConfig) -> tuple[float, Action]:
    """Next exposure and action for a dark or bright frame."""
    t = measurement.exposure_ms
    if kind == "dark":
        return t * config.recover_up_factor, "recover_up"
    ratio = 1.0 / config.recover_down_factor
    asw = measurement.asw_px
    if asw is not None and math.isfinite(asw) and asw > 0:
        ratio = min(ratio, config.target_px / asw)
    return t * ratio, "recover_down"


def start_state(exposure_ms: float, config: ControlConfig) -> ControlState:
    """The state before a first frame taken at ``exposure_ms`` (clamped to the limits).

    Raises:
        ValueError: the exposure is not positive and finite.
    """
    if not (math.isfinite(exposure_ms) and exposure_ms > 0):
        raise ValueError(f"exposure_ms must be positive and finite, got {exposure_ms}")
    return ControlState(exposure_ms=clamp_exposure(exposure_ms, config))


# -- the paper's linear iteration -----------------------------------------------------


@dataclass(frozen=True)
class LinearIteration:
    """The paper's linear iteration, eq. 13: ``T(q+1) = C_set / C(q) * T(q)``.

    The line through the origin and (T(q), C(q)) is taken for the ASW(T) curve.
    In band the exposure is kept (the paper stops iterating); out of band it
    iterates, with the recovery rules and the cap Q of the module doc.
    """

    config: ControlConfig = field(default_factory=ControlConfig)

    @property
    def uses_wide_asw(self) -> bool:
        return False

    @property
    def selects_by_band(self) -> bool:
        return True

    def initial_state(self, exposure_ms: float) -> ControlState:
        return start_state(exposure_ms, self.config)

    def step(self, state: ControlState, measurement: Measurement) -> tuple[ControlState, float]:
        cfg = self.config
        t = _exposure(measurement)
        kind = classify(measurement, cfg)
        if kind == "in_band":
            return replace(state, exposure_ms=t, iterations=0, in_band=True, action="hold"), t
        if state.iterations >= cfg.max_iterations:
            held = clamp_exposure(t, cfg)
            return replace(state, exposure_ms=held, iterations=0, in_band=False,
                           action="cap_hold"), held
        action: Action
        if kind == "out_of_band":
            assert measurement.asw_px is not None
            nxt, action = t * cfg.target_px / measurement.asw_px, "iterate"  # eq. 13
        else:
            nxt, action = _recover(kind, measurement, cfg)
        nxt = clamp_exposure(nxt, cfg)
        return replace(state, exposure_ms=nxt, iterations=state.iterations + 1, in_band=False,
                       action=action), nxt


# -- ours: the secant controller --------------------------------------------------------


@dataclass(frozen=True)
class SecantController:
    """Eq. 13 with an intercept: the ASW(T) line need not pass through the origin.

    With the intercept a of ``ASW ~ a + b T`` estimated from the last two
    trustworthy frames (a secant), the step is

        T(q+1) = T(q) * (C_set - a) / (C(q) - a),

    which is eq. 13 for a = 0 and lands on C_set in one step on any affine curve.
    The intercept comes from ``b = (C(q) - C(q-1)) / (T(q) - T(q-1))``,
    ``a = C(q) - b T(q)`` when the pair is informative (exposures and ASWs far
    enough apart, b positive and not too flat); otherwise the last estimate is
    kept, and a falling slope resets it to 0: the paper's linear iteration. The
    intercept used is clamped to at most ``offset_max_frac * min(C_set, C(q))``
    (and at least -C_set), and an out-of-band step to ``max_step_ratio``.

    A bright frame (the ASW at the BPNN's 31 px ceiling, or above theta_w) that
    carries ``wide_asw_px`` is stepped on that width like any other out-of-band
    frame: from ten times the right exposure one step lands near C_set, where
    the recovery factor needs two or three.

    Unlike the paper, it keeps correcting in band: the step's ratio raised to
    ``in_band_gain`` (a damped move toward C_set; none within ``deadband_px``).
    Keeping the ASW centred as the surface changes along a scan leaves more
    margin before the next frame leaves the band.
    """

    config: ControlConfig = field(default_factory=ControlConfig)

    @property
    def uses_wide_asw(self) -> bool:
        return True

    @property
    def selects_by_band(self) -> bool:
        return True

    def initial_state(self, exposure_ms: float) -> ControlState:
        return replace(start_state(exposure_ms, self.config), offset_px=self.config.prior_offset_px)

    def step(self, state: ControlState, measurement: Measurement) -> tuple[ControlState, float]:
        cfg = self.config
        t = _exposure(measurement)
        kind = classify(measurement, cfg)
        wide = measurement.wide_asw_px
        if kind == "bright" and wide is not None and math.isfinite(wide) and wide > cfg.band_px[1]:
            # The stripe outgrew the 31-px window, but a wider window still measures
            # it on the same scale: step on that width instead of a blind recovery.
            measurement = replace(measurement, asw_px=wide)
            kind = "out_of_band"
        if kind in ("dark", "bright"):
            if state.iterations >= cfg.max_iterations:
                held = clamp_exposure(t, cfg)
                return replace(state, exposure_ms=held, iterations=0, in_band=False,
                               action="cap_hold", previous=None), held
            nxt = clamp_exposure(_recover(kind, measurement, cfg)[0], cfg)
            recovery: Action = "recover_up" if kind == "dark" else "recover_down"
            return replace(state, exposure_ms=nxt, iterations=state.iterations + 1,
                           in_band=False, action=recovery, previous=None), nxt

        asw = measurement.asw_px
        assert asw is not None
        measured = state.previous is not None
        offset = self._offset(state, t, asw)
        if not measured and offset == cfg.prior_offset_px and cfg.prior_offset_px > 0:
            # The prior, tapered for stripes barely wider than it (a narrow stripe
            # says little about the intercept, and a large one would blow up the step).
            offset *= min(max((asw - cfg.prior_offset_px) / cfg.prior_offset_px, 0.0), 1.0)
        a = max(min(offset, cfg.offset_max_frac * min(cfg.target_px, asw)), -cfg.target_px)
        ratio = (cfg.target_px - a) / (asw - a)
        state = replace(state, previous=(t, asw), offset_px=offset)
        if kind == "in_band":
            if abs(asw - cfg.target_px) <= cfg.deadband_px or cfg.in_band_gain == 0:
                return replace(state, exposure_ms=t, iterations=0, in_band=True,
                               action="hold"), t
            nxt = clamp_exposure(t * ratio**cfg.in_band_gain, cfg)
            return replace(state, exposure_ms=nxt, iterations=0, in_band=True,
                           action="correct"), nxt
        if state.iterations >= cfg.max_iterations:
            held = clamp_exposure(t, cfg)
            return replace(state, exposure_ms=held, iterations=0, in_band=False,
                           action="cap_hold"), held
        ratio = min(max(ratio, 1.0 / cfg.max_step_ratio), cfg.max_step_ratio)
        nxt = clamp_exposure(t * ratio, cfg)
        action: Action = "secant" if measured else "iterate"
        return replace(state, exposure_ms=nxt, iterations=state.iterations + 1, in_band=False,
                       action=action), nxt

    def _offset(self, state: ControlState, exposure_ms: float, asw_px: float) -> float:
        """The intercept estimate after this frame, px (see the class doc)."""
        cfg = self.config
        if state.previous is None:
            return state.offset_px
        t0, c0 = state.previous
        dt, dc = exposure_ms - t0, asw_px - c0
        if abs(dt) < cfg.min_step_rel * max(t0, exposure_ms) or abs(dc) < cfg.min_delta_asw_px:
            return state.offset_px
        slope = dc / dt
        if slope <= 0:
            return cfg.prior_offset_px
        if slope * exposure_ms / asw_px < cfg.min_elasticity:
            return state.offset_px
        a = asw_px - slope * exposure_ms
        return max(min(a, cfg.offset_max_frac * cfg.target_px), -cfg.target_px)
