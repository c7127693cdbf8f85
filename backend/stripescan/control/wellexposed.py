"""``well_exposed``: the exposure whose predicted centres carry the most information.

Why (docs/control.md, "Ours, second try: well_exposed"): a column's centre is best when
its peak sits near the clip level and worse both ways. Measured against the truth on
fixed scans of the four sample parts (15 exposures 0.7-16 ms, tuning seed 200), the
error at 70-90 DN is 1.13-1.40 times the part's best, the best lies between 0.84 and
1.2 times the clip level, and past it the error grows (1.26-1.42 x at 1.2-1.5, 2-2.2 x
at 2-3); past 5 x the clip the stripe blooms wider than theta_w and the column gives no
point. Rules that hold one statistic of the peaks (intensity: the median at 220 DN;
clip_share: 15 % clipped) are right for one spread of peaks only. The sensor is linear
above its black clamp: a column's gray plus the clamp's offset grows in proportion to
the exposure, so one frame's column peaks predict where every column lands at any
candidate scale s of the exposure:

- an unclipped column at p DN lands at level ``((p + offset) * s - offset) / clip``
  (``offset``: the sensor profile's, 37 DN on the simulated sensor: its black clamp
  minus its dark level);
- a clipped one is over by an unknown amount: it is taken ``clipped_over`` (1.5) times
  its lower bound;
- a column at the dark level tells nothing (its signal is under the clamp).

Per frame the controller scores 41 log-spaced scales within the step bound by the sum
over the columns of :data:`WEIGHTS`, the relative information ``(sigma_best / sigma)
** 2`` of a centre at its predicted level (0 under theta_g: no point), and takes the
best, the brightest of equal ones; it holds when no scale beats the frame's own
exposure by ``hold_gain`` (2 %), so frame-to-frame noise does not make it wander.
When no column is clipped the prediction is exact and the step may reach
``exact_step`` (x4); else it is bounded as the intensity baseline's (x2, halved on a
reversal: :func:`stripescan.control.intensity.bounded_next`). Too few lit columns step
up by ``recover_up_factor``; clip_share's width guard (the BPNN's ASW above the band's
top: never up, down by ``band_top / ASW``) is kept. Every frame with centres gives
points (``selects_by_band`` is False).

Parameters: theta_g (``spot_threshold_dn``), the clip level (``saturation_dn``), the
band's top, the exposure limits, the offset and the dark level (``offset_dn``,
``dark_dn``: the sensor profile's, measured by ``stripescan profile``; without a
profile the simulated sensor's, 37 and 3 DN) come from the run's
:class:`ControlConfig`; :data:`WEIGHTS`, ``clipped_over``, ``exact_step`` and ``hold_gain``
are design constants chosen on tuning seeds 200 and 201 of the four sample parts
(never the study's seeds 0-4).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
import numpy.typing as npt

from stripescan.control.controllers import (
    Action,
    ControlConfig,
    ControlState,
    Measurement,
)
from stripescan.control.intensity import PeaksController, bounded_next, measured_peaks

CANDIDATES = 41
"""Scales evaluated per frame, log-spaced over the bounded step (x1/max to x max)."""

LEVELS = (0.27, 0.31, 0.41, 0.54, 0.70, 0.84, 0.94, 1.10, 1.34, 1.73, 2.45, 3.87, 6.32)
"""A column's level: its peak over the clip level (linear: above 1 it is clipped)."""

WEIGHTS = (0.60, 0.65, 0.74, 0.82, 0.90, 0.95, 1.00, 0.93, 0.75, 0.54, 0.38, 0.19, 0.04)
"""The relative information ``(sigma_best / sigma) ** 2`` of a column at each of
:data:`LEVELS` (times its chance of giving a point), from the centre error against the
truth per level: fixed scans at 15 exposures 0.7-16 ms of the four sample parts, tuning
seed 200, each part's curve divided by its best, then averaged (docs/control.md); 0
under theta_g and past the last level."""


def predicted_levels(column_peaks_dn: npt.ArrayLike, scale: float, *, offset_dn: float,
                     clip_dn: float, clipped_over: float) -> npt.NDArray[np.float64]:
    """Each column's level (peak over the clip, unclipped: above 1 when over) at
    ``scale`` times the exposure (module doc): linear in the gray plus ``offset_dn``;
    a clipped column is taken ``clipped_over`` times its lower bound."""
    p = np.asarray(column_peaks_dn, dtype=np.float64)
    lifted = np.where(p >= clip_dn, (clip_dn + offset_dn) * clipped_over, p + offset_dn)
    return (lifted * scale - offset_dn) / clip_dn


def predicted_information(column_peaks_dn: npt.ArrayLike, scale: float, *, low_dn: float,
                          clip_dn: float, offset_dn: float, dark_dn: float,
                          clipped_over: float = 1.0) -> float:
    """The frame's predicted information at ``scale`` times the exposure: the sum of
    :data:`WEIGHTS` over the columns' predicted levels, 0 for a column under ``low_dn``
    (theta_g); columns at the dark level (``dark_dn`` + 1 or less) are not counted."""
    p = np.asarray(column_peaks_dn, dtype=np.float64).ravel()
    known = p[p > dark_dn + 1.0]
    level = predicted_levels(known, scale, offset_dn=offset_dn, clip_dn=clip_dn,
                             clipped_over=clipped_over)
    w = np.interp(np.log(np.maximum(level, 1e-6)), np.log(LEVELS), WEIGHTS, left=0.0, right=0.0)
    return float(np.sum(w[level * clip_dn >= low_dn]))


@dataclass(frozen=True)
class WellExposedController(PeaksController):
    """The exposure with the most predicted information (module doc): a pure step.

    Attributes:
        config: theta_g, the clip level, the band, the bounded step and the limits.
        clipped_over: how far over the clip a clipped column is taken to be.
        exact_step: the step bound when no column is clipped (the prediction is exact).
        hold_gain: the least predicted gain over the frame's own exposure that steps.

    The sensor's offset and dark level are the config's (``offset_dn``, ``dark_dn``:
    its sensor profile's).
    """

    config: ControlConfig = field(default_factory=ControlConfig)
    clipped_over: float = 1.5
    exact_step: float = 4.0
    hold_gain: float = 0.02

    def __post_init__(self) -> None:
        if not (self.clipped_over >= 1 and self.exact_step > 1 and self.hold_gain >= 0):
            raise ValueError(f"need clipped_over >= 1, exact_step > 1 and hold_gain >= 0, got "
                             f"{self.clipped_over}, {self.exact_step}, {self.hold_gain}")

    def best_scale(self, column_peaks_dn: npt.ArrayLike, reach: float | None = None
                   ) -> tuple[float, float]:
        """(the chosen scale, its predicted information) of one frame; of equal ones
        the brightest. Scales from 1 / ``reach`` to ``reach`` (None: the bounded step)."""
        cfg = self.config
        top = float(np.log(cfg.intensity_max_step if reach is None else reach))
        scales = np.exp(np.linspace(-top, top, CANDIDATES))
        info = np.array([predicted_information(
            column_peaks_dn, float(s), low_dn=cfg.spot_threshold_dn, clip_dn=cfg.saturation_dn,
            offset_dn=cfg.offset_dn, dark_dn=cfg.dark_dn, clipped_over=self.clipped_over)
            for s in scales])
        here = info[CANDIDATES // 2]  # scale 1: the frame's own exposure
        if info.max() <= here * (1.0 + self.hold_gain):
            return 1.0, float(here)
        pick = int(np.flatnonzero(info >= info.max())[-1])
        return float(scales[pick]), float(info[pick])

    def step(self, state: ControlState, measurement: Measurement) -> tuple[ControlState, float]:
        """One frame's step (module doc).

        Raises:
            ValueError: the measurement has no column peaks, or a bad exposure.
        """
        cfg = self.config
        t, peaks = measured_peaks(measurement, "well_exposed")
        p = np.asarray(peaks, dtype=np.float64)
        lit = float(np.mean(p >= cfg.spot_threshold_dn)) if p.size else 0.0
        action: Action
        exact = not np.any(p >= cfg.saturation_dn)  # nothing clipped: the prediction is exact
        bound = replace(cfg, intensity_max_step=max(self.exact_step, cfg.intensity_max_step)
                        ) if exact else cfg
        if lit < cfg.min_spot_fraction:
            ratio, action = cfg.recover_up_factor, "recover_up"
        else:
            ratio, _ = self.best_scale(p, bound.intensity_max_step)
            action = "iterate" if ratio != 1.0 else "hold"
        asw = measurement.asw_px
        top = cfg.band_px[1]
        if asw is not None and asw > top and lit > 0:  # clip_share's width guard
            ratio, action = min(ratio, top / asw), "recover_down"
        return bounded_next(state, t, None if action == "hold" else ratio, action, bound)
