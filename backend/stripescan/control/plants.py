"""Synthetic ASW(T) plants and a closed loop, to compare controllers without a rig.

The paper finds ASW growing monotonically and nearly linearly with the exposure
time, with a slope that changes from one intersection profile to the next, and one
material (its Fig. 6 curve d) rising fast and then levelling off (sec. 4). The
plants below model those shapes; :func:`simulate` runs a controller against one,
frame by frame, as the scan loop would.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import numpy.typing as npt

from stripescan.control.controllers import Action, Controller, Measurement, in_band


class Plant(Protocol):
    """The true ASW of frame ``frame`` taken at ``exposure_ms``, px."""

    def asw_px(self, exposure_ms: float, frame: int) -> float: ...


@dataclass(frozen=True)
class AffinePlant:
    """ASW = offset_px + gain_px_per_ms * T; through the origin when offset_px = 0."""

    offset_px: float
    gain_px_per_ms: float

    def asw_px(self, exposure_ms: float, frame: int) -> float:
        return self.offset_px + self.gain_px_per_ms * exposure_ms


@dataclass(frozen=True)
class PowerPlant:
    """ASW = gain_px * (T / 1 ms) ** exponent; concave (fast, then levelling) for exponent < 1."""

    gain_px: float
    exponent: float = 0.5

    def asw_px(self, exposure_ms: float, frame: int) -> float:
        return self.gain_px * exposure_ms**self.exponent


@dataclass(frozen=True)
class DriftingPlant:
    """An affine plant whose gain drifts along a scan, as over a curved part.

    ``gain(k) = gain_px_per_ms * exp(log_amplitude * sin(2 pi k / period_frames))``:
    with the defaults the gain swings by a factor e (x0.6 to x1.65) every 60 frames,
    at most about 5 % from one frame to the next.
    """

    offset_px: float
    gain_px_per_ms: float
    log_amplitude: float = 0.5
    period_frames: float = 60.0

    def gain(self, frame: int) -> float:
        phase = 2.0 * math.pi * frame / self.period_frames
        return self.gain_px_per_ms * math.exp(self.log_amplitude * math.sin(phase))

    def asw_px(self, exposure_ms: float, frame: int) -> float:
        return self.offset_px + self.gain(frame) * exposure_ms


@dataclass(frozen=True)
class NoisyPlant:
    """Another plant plus Gaussian noise of ``sigma_px``, seeded per (seed, frame)."""

    base: Plant
    sigma_px: float
    seed: int = 0

    def asw_px(self, exposure_ms: float, frame: int) -> float:
        noise = np.random.default_rng((self.seed, frame)).normal(0.0, self.sigma_px)
        return self.base.asw_px(exposure_ms, frame) + float(noise)


def measure(
    plant: Plant,
    exposure_ms: float,
    frame: int,
    *,
    floor_px: float = 1.0,
    ceiling_px: float = 31.0,
    too_wide_px: float = 25.0,
    wide_ceiling_px: float = 120.0,
) -> Measurement:
    """What the stripe measurement reports for one frame of a plant.

    Below ``floor_px`` no column is effective (ASW None); at ``ceiling_px`` (the
    BPNN's largest output, n = 31 px) the width stops growing and the frame counts
    as all saturated. A width above ``too_wide_px`` (theta_w) also comes with the wide
    window's width (``wide_asw_px``, as the scan loop measures it), which tops
    out at ``wide_ceiling_px`` (GF's bound: 6 x 20 px).
    """
    asw = plant.asw_px(exposure_ms, frame)
    if not asw >= floor_px:
        return Measurement(asw_px=None, exposure_ms=exposure_ms)
    wide = min(asw, wide_ceiling_px) if asw > too_wide_px else None
    if asw >= ceiling_px:
        return Measurement(asw_px=ceiling_px, exposure_ms=exposure_ms, saturated_fraction=1.0,
                           wide_asw_px=wide)
    return Measurement(asw_px=asw, exposure_ms=exposure_ms, wide_asw_px=wide)


@dataclass(frozen=True, eq=False)
class Trace:
    """A closed-loop run, one entry per frame.

    Attributes:
        exposure_ms: (F,) exposure of each frame, ms.
        asw_px: (F,) measured ASW, px (NaN where none was measured).
        in_band: (F,) bool, the frame was valid (ASW in band).
        actions: the controller's action after each frame.
    """

    exposure_ms: npt.NDArray[np.float64]
    asw_px: npt.NDArray[np.float64]
    in_band: npt.NDArray[np.bool_]
    actions: tuple[Action, ...]

    def frames_to_band(self) -> int | None:
        """Frames taken up to and including the first valid one (1: the first); None: never."""
        hits = np.flatnonzero(self.in_band)
        return int(hits[0]) + 1 if hits.size else None

    def invalid_fraction(self) -> float:
        """R_in = N_inval / N_total (paper eq. 15), 0 to 1."""
        return float(1.0 - self.in_band.mean()) if self.in_band.size else 0.0


def simulate(
    controller: Controller,
    plant: Plant,
    exposure_ms: float,
    *,
    n_frames: int,
    floor_px: float = 1.0,
    ceiling_px: float = 31.0,
) -> Trace:
    """Run ``controller`` against ``plant`` for ``n_frames``, the first at ``exposure_ms``."""
    state = controller.initial_state(exposure_ms)
    t = state.exposure_ms
    exposures = np.empty(n_frames)
    widths = np.full(n_frames, np.nan)
    valid = np.zeros(n_frames, dtype=bool)
    actions: list[Action] = []
    for k in range(n_frames):
        m = measure(plant, t, k, floor_px=floor_px, ceiling_px=ceiling_px)
        exposures[k] = t
        if m.asw_px is not None:
            widths[k] = m.asw_px
        valid[k] = in_band(m.asw_px, controller.config)
        state, t = controller.step(state, m)
        actions.append(state.action)
    return Trace(exposure_ms=exposures, asw_px=widths, in_band=valid, actions=tuple(actions))
