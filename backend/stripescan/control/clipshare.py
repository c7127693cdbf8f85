"""``clip_share``: our controller, exposure set by the share of the stripe at the clip level.

Why (docs/control.md, "clip_share"): over-exposure is what costs accuracy. A column
whose peak clips at 255 DN has lost the top of its profile and, with blooming, spills
charge along the stripe; its centre is 15-30 % worse per x1.39 exposure step. Under-
exposure costs points: a column whose peak stays under theta_g gives none. The
exposure that balances the two lets only the brightest few columns of a frame touch
the clip level. A lit column's gray plus the sensor's offset (``offset_dn``, the sensor
profile's: 37 DN on the simulator, its black clamp minus its dark level) grows in
proportion to the exposure, so one frame tells how far that is: the ``(1 - clip_share)``
quantile q of the lit columns' peaks reaches 255 DN at ``T * (255 + offset) / (q +
offset)``. (Its first version scaled the raw peak, ``T * 255 / q``: on a sensor with a
black clamp that over-steps a dim frame: at q = 100 DN it asks x2.55 where x2.13 brings
the quantile to the clip, and a frame in the tolerance band is reached only by the
damping's undershoot.)

Per frame, from the column peaks and the BPNN's ASW:

- lit columns: peaks at least ``spot_threshold_dn`` (theta_g); fewer than
  ``min_spot_fraction`` of the columns lit: step up;
- more than ``clip_share`` of the lit columns clipped: step down by the share that
  should clip over the share that does (``clip_share / clipped``), since how far
  over a clipped column is cannot be read;
- else the step ``((saturation_dn + offset_dn) / (q + offset_dn)) ** intensity_gain``
  that brings the quantile to the clip level; within ``tolerance_dn`` of it: hold;
- the width guard: a stripe wider than the band's top (the BPNN's ASW, which sees
  blooming the peaks cannot: a clipped column is 255 however far over it is) is
  never stepped up, and is stepped down by ``band_top / ASW``.

Every step is bounded as the intensity baseline's is (x2, halved on a reversal:
:func:`stripescan.control.intensity.bounded_log_step`) and clamped to the camera's
limits. Like a fixed run, every frame with centres gives points (``selects_by_band``
is False). Its parameters are the sensor's: theta_g, the clip level and the band
(the sensor profile's favourite width +-20 %); ``clip_share`` (15 %) is a design
constant, chosen among 2, 5, 15 and 30 % on seeds 200 and 201 of the four sample
parts (not the study's seeds), not fitted to a part.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from stripescan.control.controllers import (
    Action,
    ControlConfig,
    ControlState,
    Measurement,
)
from stripescan.control.intensity import PeaksController, bounded_next, measured_peaks


def clip_statistics(column_peaks_dn: np.ndarray, config: ControlConfig
                    ) -> tuple[float, float, float | None]:
    """(lit share of the columns, clipped share of the lit ones, the ``1 - clip_share``
    quantile of the lit peaks in DN, None without lit columns) of one frame."""
    peaks = np.asarray(column_peaks_dn, dtype=np.float64).ravel()
    lit = peaks[peaks >= config.spot_threshold_dn]
    if not peaks.size or not lit.size:
        return 0.0, 0.0, None
    clipped = float(np.mean(lit >= config.saturation_dn))
    q = float(np.quantile(lit, 1.0 - config.clip_share))
    return lit.size / peaks.size, clipped, q


def clip_step(quantile_dn: float, config: ControlConfig) -> float:
    """The exposure factor that brings a quantile at ``quantile_dn`` to the clip level,
    damped: ``((clip + offset) / (q + offset)) ** intensity_gain`` (module doc)."""
    off = config.offset_dn
    return float(((config.saturation_dn + off) / (quantile_dn + off)) ** config.intensity_gain)


@dataclass(frozen=True)
class ClipShareController(PeaksController):
    """Exposure by the clipped share of the stripe (module doc): a pure step."""

    config: ControlConfig = field(default_factory=ControlConfig)

    def step(self, state: ControlState, measurement: Measurement) -> tuple[ControlState, float]:
        """One frame's step (module doc).

        Raises:
            ValueError: the measurement has no column peaks, or a bad exposure.
        """
        cfg = self.config
        t, peaks = measured_peaks(measurement, "clip_share")
        lit, clipped, q = clip_statistics(peaks, cfg)
        action: Action
        if q is None or lit < cfg.min_spot_fraction:
            ratio, action = cfg.recover_up_factor, "recover_up"
        elif clipped > cfg.clip_share:
            ratio, action = cfg.clip_share / clipped, "recover_down"
        elif q >= cfg.saturation_dn - cfg.tolerance_dn:
            ratio, action = 1.0, "hold"
        else:
            ratio, action = clip_step(q, cfg), "iterate"
        top = cfg.band_px[1]
        asw = measurement.asw_px
        if asw is not None and asw > top and q is not None:  # the width guard
            ratio, action = min(ratio, top / asw), "recover_down"
        return bounded_next(state, t, None if action == "hold" else ratio, action, cfg)
