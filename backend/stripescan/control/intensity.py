"""The intensity auto-exposure baseline: what cameras and commercial sensors do.

A camera's auto-exposure, and LMI Gocator's *Dynamic exposure*, hold a brightness
statistic of the image at a target gray level between a shortest and a longest
exposure; a laser line sensor also watches its spot count (columns whose peak
is bright enough to give a point) and opens up when too few columns have one.
Here, per frame, from the column peaks (:attr:`Measurement.column_peaks_dn`):

- spots: columns whose peak reaches ``spot_threshold_dn``; fewer than
  ``min_spot_fraction`` of the columns: step up by ``recover_up_factor``;
- p: the ``peak_percentile`` (50th, the median) percentile of the spots' peaks; clipped at
  ``saturation_dn``: multiply by ``saturated_step`` (how far over is unknown);
- within ``tolerance_dn`` of ``target_dn``: hold (the frame is "in target");
- else the damped multiplicative step ``T(q+1) = T(q) (target_dn / p) ** gain``.

Every step is bounded (:func:`bounded_log_step`): at most ``intensity_max_step`` (x2)
either way, and a step that reverses the last one at most half of it in log exposure,
while a step in the same direction may grow back to twice the last. The bound halves
at each reversal, so an exposure caught between "too few spots" and "saturated" (a
part brighter than the sensor's range, aluminum_stamped) converges to the edge between
them instead of cycling: with fixed x4 up / x0.5 down steps it alternated 1.6, 6.5 and
3.3 ms frames (covering 67 % of that part).

Every exposure is clamped to ``exposure_limits_ms``. It never looks at the ASW:
the stripe width is not its criterion, so a run under it keeps every frame that
has centres (``selects_by_band`` is False), as a fixed-exposure run does.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from stripescan.control.controllers import (
    Action,
    ControlConfig,
    ControlState,
    Measurement,
    clamp_exposure,
    start_state,
)


def bounded_log_step(want: float, last: float, max_step: float) -> float:
    """The step taken, in ln exposure, for a wanted ``want`` after a last step ``last``
    (module doc): within ln ``max_step``; within |last| / 2 when it reverses ``last``,
    within 2 |last| when it goes on in ``last``'s direction."""
    limit = float(np.log(max_step))
    if last != 0.0:
        limit = min(limit, abs(last) / 2 if want * last < 0 else 2 * abs(last))
    return float(np.clip(want, -limit, limit))


def measured_peaks(measurement: Measurement, who: str) -> tuple[float, np.ndarray]:
    """The frame's exposure and column peaks, checked for a controller on the peaks.

    Raises:
        ValueError: a bad exposure, or no column peaks (``who`` names the controller).
    """
    t = measurement.exposure_ms
    if not (np.isfinite(t) and t > 0):
        raise ValueError(f"measurement.exposure_ms must be positive and finite, got {t}")
    if measurement.column_peaks_dn is None:
        raise ValueError(f"{who} needs the frame's column peaks "
                         "(Measurement.column_peaks_dn)")
    return t, measurement.column_peaks_dn


def bounded_next(state: ControlState, t: float, ratio: float | None, action: Action,
                 config: ControlConfig) -> tuple[ControlState, float]:
    """The next state and exposure of a controller on the peaks that wants ``ratio``
    times the exposure ``t`` (None: hold, the frame is in target): the step bounded by
    :func:`bounded_log_step` and clamped to the camera's limits."""
    if ratio is None:
        return replace(state, exposure_ms=t, iterations=0, in_band=True, action="hold",
                       log_step=0.0), t
    step = bounded_log_step(float(np.log(ratio)), state.log_step, config.intensity_max_step)
    nxt = clamp_exposure(t * float(np.exp(step)), config)
    return replace(state, exposure_ms=nxt, iterations=state.iterations + 1, in_band=False,
                   action=action, log_step=float(np.log(nxt / t))), nxt


def peak_statistics(column_peaks_dn: np.ndarray, config: ControlConfig) -> tuple[float, float | None]:
    """(spot fraction, percentile of the spots' peaks) of one frame.

    Args:
        column_peaks_dn: (W,) the brightest gray of each column, DN.
        config: ``spot_threshold_dn`` and ``peak_percentile``.

    Returns:
        The share of columns that are spots (0..1) and the ``peak_percentile``
        percentile of their peaks, DN (None without spots).
    """
    peaks = np.asarray(column_peaks_dn, dtype=np.float64).ravel()
    if peaks.size == 0:
        return 0.0, None
    spots = peaks[peaks >= config.spot_threshold_dn]
    if spots.size == 0:
        return 0.0, None
    return spots.size / peaks.size, float(np.percentile(spots, config.peak_percentile))


class PeaksController:
    """What every controller on the column peaks shares (intensity, clip_share,
    well_exposed): no wide ASW, no selection by the band (every frame with centres gives
    points), the start state of its config."""

    config: ControlConfig

    @property
    def uses_wide_asw(self) -> bool:
        return False

    @property
    def selects_by_band(self) -> bool:
        return False

    def initial_state(self, exposure_ms: float) -> ControlState:
        return start_state(exposure_ms, self.config)


@dataclass(frozen=True)
class IntensityController(PeaksController):
    """Auto-exposure on the column peaks (module doc): a pure step over frozen state."""

    config: ControlConfig = field(default_factory=ControlConfig)

    def step(self, state: ControlState, measurement: Measurement) -> tuple[ControlState, float]:
        """One frame's step (module doc).

        Raises:
            ValueError: the measurement has no column peaks, or a bad exposure.
        """
        cfg = self.config
        t, peaks = measured_peaks(measurement, "the intensity controller")
        fraction, p = peak_statistics(peaks, cfg)
        action: Action
        ratio: float | None
        if p is None or fraction < cfg.min_spot_fraction:
            ratio, action = cfg.recover_up_factor, "recover_up"
        elif p >= cfg.saturation_dn:
            ratio, action = cfg.saturated_step, "recover_down"
        elif abs(p - cfg.target_dn) <= cfg.tolerance_dn:
            ratio, action = None, "hold"
        else:
            ratio = (cfg.target_dn / p) ** cfg.intensity_gain
            action = "iterate"
        return bounded_next(state, t, ratio, action, cfg)
