"""The favourite stripe width of a sensor, measured without ground truth.

The paper sets C_set = 10 px for its camera (sec. 5). How wide the most accurate
stripe is depends on the sensor: on the simulated one it is narrower (about
7 px, docs/results.md), because the stripe's core saturates earlier. A real
workstation cannot measure accuracy against a true surface, but it can measure
how smooth the centre line of a smooth profile is (paper Table 2), and the two
agree: docs/table2.md finds the smoothest lines where docs/results.md finds
the most accurate points.

:func:`find_set_point` sweeps the stripe width on a few profiles of a part:
for each target width it finds the exposure that gives it (GF ASW, by
bisection), takes a few frames there, and averages the moving least squares
residual (AVR) of their gray gravity centre lines. The favourite is the widest
width whose AVR is within one standard error of the smallest (the one standard
error rule: of equally smooth widths the wider leaves fewer dim columns); the
band around it keeps the paper's proportions (8..12 px around 10: +-20 %).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from stripescan.control import ControlConfig, make_controller
from stripescan.hardware.devices import Rig
from stripescan.scan.exposure import find_exposure_ms
from stripescan.scan.pipeline import PipelineConfig, initial_state, process_frame
from stripescan.stripe import BpnnModel

WIDTHS_PX: tuple[float, ...] = (5.0, 6.0, 7.0, 8.0, 9.0, 10.0, 11.0, 12.0, 14.0)
"""Target widths of the sweep, px: under-exposed to the paper's band and past it."""

BAND_HALF_WIDTH = 0.2
"""The band is the favourite width +-20 %, as the paper's 8..12 px around 10 px."""


@dataclass(frozen=True)
class SetPointRow:
    """The sweep at one target width, averaged over profiles and frames.

    Attributes:
        target_px: the GF ASW the exposure was set for, px.
        exposure_ms: mean exposure that gives it, ms.
        asw_px: mean measured BPNN ASW (what the controller sees), px.
        avr_px: mean AVR of the centre lines about their MLS fit, px.
        avr_se_px: standard error of ``avr_px``, px.
        rmse_px: mean RMSE of the same residuals, px.
        centres: mean centres per frame.
        saturated_fraction: mean share of the lit sampled columns whose peak is 255.
    """

    target_px: float
    exposure_ms: float
    asw_px: float
    avr_px: float
    avr_se_px: float
    rmse_px: float
    centres: float
    saturated_fraction: float


@dataclass(frozen=True)
class SetPointStudy:
    """What :func:`find_set_point` measured and what it recommends.

    Attributes:
        stages_mm: the profiles swept, stage positions, mm.
        frames: frames per profile and width.
        rows: one :class:`SetPointRow` per target width.
        favourite_px: the measured ASW of the favourite row, px (the set point C_set).
        band_px: the recommended band, favourite +-20 %, px.
    """

    stages_mm: tuple[float, ...]
    frames: int
    rows: tuple[SetPointRow, ...]
    favourite_px: float
    band_px: tuple[float, float]


def default_stages_mm(scan_range_mm: tuple[float, float]) -> list[float]:
    """The profiles swept when none are given: 30, 50 and 70 % along the scan range."""
    lo, hi = scan_range_mm
    return [lo + f * (hi - lo) for f in (0.3, 0.5, 0.7)]


def find_set_point(rig: Rig, stages_mm: Sequence[float], *,
                   widths_px: Sequence[float] = WIDTHS_PX, frames: int = 4,
                   model: BpnnModel | None = None) -> SetPointStudy:
    """Sweep the stripe width on ``stages_mm`` and pick the smoothest (see the module doc).

    Raises:
        ValueError: no profile, fewer than 2 frames or 3 widths, or no width gave
            a measurable centre line.
    """
    stages = tuple(float(s) for s in stages_mm)
    if not stages:
        raise ValueError("find_set_point needs at least one profile")
    if frames < 2 or len(widths_px) < 3:
        raise ValueError(f"need at least 2 frames and 3 widths, got {frames} and {len(widths_px)}")
    found = (_sweep_width(rig, stages, float(w), frames, model) for w in widths_px)
    rows = [row for row in found if row is not None]
    if not rows:
        raise ValueError("no stripe width gave a measurable centre line on these profiles")
    # The one-standard-error rule: of the widths as smooth as the smoothest within
    # its standard error, take the widest (wider stripes leave fewer dim columns).
    best = min(rows, key=lambda r: r.avr_px)
    tied = [r for r in rows if r.avr_px <= best.avr_px + best.avr_se_px]
    favourite = round(max(tied, key=lambda r: r.asw_px).asw_px, 1)
    band = (round(favourite * (1 - BAND_HALF_WIDTH), 1), round(favourite * (1 + BAND_HALF_WIDTH), 1))
    return SetPointStudy(stages_mm=stages, frames=frames, rows=tuple(rows), favourite_px=favourite,
                         band_px=band)


def _sweep_width(rig: Rig, stages: tuple[float, ...], target_px: float,
                 frames: int, model: BpnnModel | None) -> SetPointRow | None:
    """The sweep's row at one target width (None: fewer than two measurable frames).

    Each frame goes through the frame pipeline as a fixed-exposure frame: its ASW,
    saturated share, centres and their smoothness on every frame."""
    config = PipelineConfig(mode="fixed",
                            control=ControlConfig(exposure_limits_ms=rig.camera.exposure_limits_ms),
                            smooth_every=1, triangulate=False, model=model)
    controller = make_controller("linear", config.control)
    kept: list[tuple[float, float, float, float, int, float]] = []
    for stage in stages:
        exposure = find_exposure_ms(rig, stage, target_px)
        state = initial_state(controller, exposure)
        for _ in range(frames):
            frame = rig.capture(exposure, stage)
            outcome, state = process_frame(frame, state, controller=controller,
                                           calibration=rig.calibration, config=config)
            m, s = outcome.measurement, outcome.smoothness
            if m is None or m.asw_px is None or s is None:
                continue
            kept.append((exposure, m.asw_px, s.avr_px, s.rmse_px, int(outcome.center_cols.size),
                         m.saturated_fraction))
    if len(kept) < 2:
        return None
    exposures, asws, avrs, rmses, counts, sats = (np.array(c, dtype=np.float64)
                                                  for c in zip(*kept, strict=True))
    return SetPointRow(
        target_px=target_px, exposure_ms=float(np.mean(exposures)),
        asw_px=float(np.mean(asws)), avr_px=float(np.mean(avrs)),
        avr_se_px=float(np.std(avrs, ddof=1) / np.sqrt(len(avrs))),
        rmse_px=float(np.mean(rmses)), centres=float(np.mean(counts)),
        saturated_fraction=float(np.mean(sats)))
