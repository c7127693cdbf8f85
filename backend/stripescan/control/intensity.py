"""The intensity auto-exposure baseline: what cameras and commercial sensors do.

A camera's auto-exposure, and LMI Gocator's *Dynamic exposure*, hold a brightness
statistic of the image at a target gray level between a shortest and a longest
exposure; a laser line sensor also watches its spot count (columns whose peak
is bright enough to give a point) and opens up when too few columns have one.
Here, per frame, from the column peaks (:attr:`Measurement.column_peaks_dn`):

- spots: columns whose peak reaches ``spot_threshold_dn``; fewer than
  ``min_spot_fraction`` of the columns: step up by ``recover_up_factor``;
- p: the ``peak_percentile`` (90th) percentile of the spots' peaks; clipped at
  ``saturation_dn``: multiply by ``saturated_step`` (how far over is unknown);
- within ``tolerance_dn`` of ``target_dn``: hold (the frame is "in target");
- else the damped multiplicative step ``T(q+1) = T(q) (target_dn / p) ** gain``,
  the factor limited to ``max_step_ratio``.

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


@dataclass(frozen=True)
class IntensityController:
    """Auto-exposure on the column peaks (module doc): a pure step over frozen state."""

    config: ControlConfig = field(default_factory=ControlConfig)

    @property
    def uses_wide_asw(self) -> bool:
        return False

    @property
    def selects_by_band(self) -> bool:
        return False

    def initial_state(self, exposure_ms: float) -> ControlState:
        return start_state(exposure_ms, self.config)

    def step(self, state: ControlState, measurement: Measurement) -> tuple[ControlState, float]:
        """One frame's step (module doc).

        Raises:
            ValueError: the measurement has no column peaks, or a bad exposure.
        """
        cfg = self.config
        t = measurement.exposure_ms
        if not (np.isfinite(t) and t > 0):
            raise ValueError(f"measurement.exposure_ms must be positive and finite, got {t}")
        if measurement.column_peaks_dn is None:
            raise ValueError("the intensity controller needs the frame's column peaks "
                             "(Measurement.column_peaks_dn)")
        fraction, p = peak_statistics(measurement.column_peaks_dn, cfg)
        action: Action
        if p is None or fraction < cfg.min_spot_fraction:
            ratio, action = cfg.recover_up_factor, "recover_up"
        elif p >= cfg.saturation_dn:
            ratio, action = cfg.saturated_step, "recover_down"
        elif abs(p - cfg.target_dn) <= cfg.tolerance_dn:
            return replace(state, exposure_ms=t, iterations=0, in_band=True, action="hold"), t
        else:
            ratio = (cfg.target_dn / p) ** cfg.intensity_gain
            ratio = min(max(ratio, 1.0 / cfg.max_step_ratio), cfg.max_step_ratio)
            action = "iterate"
        nxt = clamp_exposure(t * ratio, cfg)
        return replace(state, exposure_ms=nxt, iterations=state.iterations + 1, in_band=False,
                       action=action), nxt
