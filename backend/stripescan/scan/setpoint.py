"""The favourite stripe width of a sensor, measured without ground truth.

Two methods (:data:`SetPointMethod`):

- ``"paper"`` (the default): the paper's own criterion (sec. 6.2, with its Fig. 3a):
  "the favorite cross section profiles of a stripe image should be the ones that
  have the maximum gray value and are not saturated", and the favourite width is
  the width (GF, 6 sigma, sec. 3.2) of those profiles. :func:`find_paper_set_point`
  takes a short exposure sweep on a few profiles of the part, keeps the columns
  whose peak is below the camera's saturation level, and of those the brightest
  :data:`BRIGHTEST_FRACTION` (the paper names the brightest unsaturated profile;
  a share of them makes one noisy column count less); the set point is their
  median GF width.
- ``"smoothness"`` (our extension, below): the width whose centre lines are smoothest.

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
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from stripescan.control import ControlConfig, make_controller
from stripescan.devices.protocols import Rig
from stripescan.scan.exposure import find_exposure_ms
from stripescan.scan.pipeline import (
    PipelineConfig,
    initial_state,
    process_frame,
    profile_thresholds,
)
from stripescan.stripe import THETA_G, BpnnModel, extract_profiles, profile_widths

SetPointMethod = Literal["paper", "smoothness"]
SET_POINT_METHODS: tuple[SetPointMethod, ...] = ("paper", "smoothness")

WIDTHS_PX: tuple[float, ...] = (5.0, 6.0, 7.0, 8.0, 9.0, 10.0, 11.0, 12.0, 14.0)
"""Target widths of the sweep, px: under-exposed to the paper's band and past it."""

BAND_HALF_WIDTH = 0.2
"""The band is the favourite width +-20 %, as the paper's 8..12 px around 10 px."""

EXPOSURES_MS: tuple[float, ...] = tuple(float(0.25 * 2 ** (k / 2)) for k in range(13))
"""The paper method's sweep, ms: 0.25 to 16 ms in steps of sqrt(2) (the peak gray of
a column rises by sqrt(2) a step, so some frame shows it just below saturation)."""

SATURATED_STOP = 0.99
"""The paper method's sweep stops after an exposure at which this share of the effective
columns clips: a longer one adds no unsaturated bright column worth its frames (on 8
parts x 2 seeds the favourite moved by at most 0.1 px, issue 24; docs/benchmarks.md)."""

BRIGHTEST_FRACTION = 0.1
"""The share of the unsaturated columns (by peak gray) the paper method takes."""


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
class ExposureRow:
    """The paper method's sweep at one exposure, over profiles and frames.

    Attributes:
        exposure_ms: the exposure, ms.
        effective_columns: mean effective sampled columns per frame (peak >= theta_g).
        saturated_fraction: share of them whose peak is at the saturation level.
        width_px: median GF width of the unsaturated ones, px (None: none).
        brightest: how many of them are among the brightest unsaturated columns.
    """

    exposure_ms: float
    effective_columns: float
    saturated_fraction: float
    width_px: float | None
    brightest: int


@dataclass(frozen=True)
class SetPointStudy:
    """What :func:`find_set_point` measured and what it recommends.

    Attributes:
        stages_mm: the profiles swept, stage positions, mm.
        frames: frames per profile and width.
        rows: one :class:`SetPointRow` per target width.
        favourite_px: the set point C_set, px: the measured ASW of the favourite row
            (smoothness), or the median GF width of the brightest unsaturated
            columns (paper).
        band_px: the recommended band, favourite +-20 %, px.
        method: how it was measured.
        sweep: the paper method's rows, one per exposure (empty for smoothness).
        peak_threshold_dn: the paper method's lowest peak among the brightest
            unsaturated columns, DN (None for smoothness).
    """

    stages_mm: tuple[float, ...]
    frames: int
    rows: tuple[SetPointRow, ...]
    favourite_px: float
    band_px: tuple[float, float]
    method: SetPointMethod = "smoothness"
    sweep: tuple[ExposureRow, ...] = field(default=())
    peak_threshold_dn: float | None = None


def band_around(favourite_px: float) -> tuple[float, float]:
    """The recommended band: the favourite width +-20 %, rounded to 0.1 px."""
    return (round(favourite_px * (1 - BAND_HALF_WIDTH), 1),
            round(favourite_px * (1 + BAND_HALF_WIDTH), 1))


DEFAULT_FRAMES: dict[SetPointMethod, int] = {"paper": 2, "smoothness": 4}
"""Frames per profile and sweep step of each method when none are asked for (the paper
method's sweep has 13 steps, the smoothness sweep 9 widths)."""


def measure_set_point(rig: Rig, stages_mm: Sequence[float], *,
                      method: SetPointMethod = "paper", frames: int | None = None,
                      model: BpnnModel | None = None) -> SetPointStudy:
    """The set point by ``method`` (see the module doc); ``frames`` per profile and
    sweep step (None: :data:`DEFAULT_FRAMES`).

    Raises:
        ValueError: an unknown method, or what the method raises.
    """
    if method not in DEFAULT_FRAMES:
        raise ValueError(f"unknown set-point method {method!r} (known: "
                         f"{', '.join(SET_POINT_METHODS)})")
    n = DEFAULT_FRAMES[method] if frames is None else frames
    if method == "paper":
        return find_paper_set_point(rig, stages_mm, frames=n)
    return find_set_point(rig, stages_mm, frames=n, model=model)


def find_paper_set_point(rig: Rig, stages_mm: Sequence[float], *,
                         exposures_ms: Sequence[float] = EXPOSURES_MS, frames: int = 2,
                         brightest_fraction: float = BRIGHTEST_FRACTION,
                         theta_g: float | None = None) -> SetPointStudy:
    """The paper's set point (sec. 6.2): the median GF width of the brightest
    unsaturated columns over an exposure sweep on ``stages_mm``; effective columns
    reach ``theta_g`` (None: the rig's calibration's sensor profile's).

    Raises:
        ValueError: no profile, fewer than 1 frame or 3 exposures, or no
            unsaturated effective column in the whole sweep.
    """
    stages = tuple(float(s) for s in stages_mm)
    if not stages:
        raise ValueError("the set point needs at least one profile")
    if frames < 1 or len(exposures_ms) < 3:
        raise ValueError(f"need at least 1 frame and 3 exposures, got {frames} and "
                         f"{len(exposures_ms)}")
    lo_ms, hi_ms = rig.camera.exposure_limits_ms
    theta = rig.calibration.profile.theta_g_dn if theta_g is None else theta_g
    sweep = []
    for t in exposures_ms:  # up the exposures until nearly every column clips
        columns = _exposure_columns(rig, stages, float(t), frames, theta)
        sweep.append((float(np.clip(t, lo_ms, hi_ms)), columns))
        if columns[2].size and columns[2].mean() >= SATURATED_STOP:
            break
    unsat = [(peaks[~sat], widths[~sat]) for _, (peaks, widths, sat) in sweep]
    threshold, favourite = brightest_unsaturated_width(unsat, brightest_fraction)
    rows = tuple(ExposureRow(
        exposure_ms=t, effective_columns=peaks.size / (len(stages) * frames),
        saturated_fraction=float(sat.mean()) if sat.size else 0.0,
        width_px=float(np.median(w)) if w.size else None,
        brightest=int(np.count_nonzero(p >= threshold)))
        for (t, (peaks, _, sat)), (p, w) in zip(sweep, unsat, strict=True))
    return SetPointStudy(stages_mm=stages, frames=frames, rows=(), favourite_px=favourite,
                         band_px=band_around(favourite), method="paper", sweep=rows,
                         peak_threshold_dn=threshold)


def brightest_unsaturated_width(
        unsaturated: Sequence[tuple[np.ndarray, np.ndarray]],
        brightest_fraction: float = BRIGHTEST_FRACTION) -> tuple[float, float]:
    """The paper's favourite width (sec. 6.2) from unsaturated effective columns.

    Args:
        unsaturated: per frame or exposure, the (K,) peak gray and (K,) GF width (px) of
            its unsaturated effective columns.
        brightest_fraction: the share of them, by peak, that counts as the brightest.

    Returns:
        (the lowest peak among the brightest, DN; their median width rounded to 0.1 px).

    Raises:
        ValueError: no unsaturated effective column at all.
    """
    all_peaks = np.concatenate([p for p, _ in unsaturated]) if unsaturated else np.zeros(0)
    if all_peaks.size == 0:
        raise ValueError("no unsaturated effective column in the exposure sweep")
    threshold = float(np.quantile(all_peaks, 1.0 - brightest_fraction, method="higher"))
    picked = np.concatenate([w[p >= threshold] for p, w in unsaturated])
    return threshold, round(float(np.median(picked)), 1)


def frame_columns(image: np.ndarray, *, theta_g: float | None = None,
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every effective sampled column (interval 10) of one frame: (K,) peak gray, (K,)
    GF width 6 sigma px, (K,) bool saturated (``theta_g`` None: the paper's)."""
    top = np.iinfo(image.dtype).max if image.dtype.kind in "ui" else 255
    profiles = extract_profiles(image, interval=10,
                                theta_g=THETA_G if theta_g is None else theta_g)
    return (profiles.peak_gray.astype(np.float64), profile_widths(profiles, image, method="gf"),
            profiles.peak_gray >= top)


def _exposure_columns(rig: Rig, stages: tuple[float, ...], exposure_ms: float,
                      frames: int, theta_g: float,
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every effective sampled column (interval 10) of ``frames`` frames per profile at
    one exposure: (K,) peak gray, (K,) GF width 6 sigma px, (K,) bool saturated."""
    peaks, widths, saturated = [], [], []
    for stage in stages:
        for _ in range(frames):
            image = rig.capture(exposure_ms=exposure_ms, stage_mm=stage).image
            peak, width, sat = frame_columns(image, theta_g=theta_g)
            peaks.append(peak)
            widths.append(width)
            saturated.append(sat)
    return np.concatenate(peaks), np.concatenate(widths), np.concatenate(saturated)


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
    return SetPointStudy(stages_mm=stages, frames=frames, rows=tuple(rows), favourite_px=favourite,
                         band_px=band_around(favourite), method="smoothness")


def _sweep_width(rig: Rig, stages: tuple[float, ...], target_px: float,
                 frames: int, model: BpnnModel | None) -> SetPointRow | None:
    """The sweep's row at one target width (None: fewer than two measurable frames).

    Each frame goes through the frame pipeline as a fixed-exposure frame: its ASW,
    saturated share, centres and their smoothness on every frame."""
    config = PipelineConfig(mode="fixed",
                            control=ControlConfig(exposure_limits_ms=rig.camera.exposure_limits_ms),
                            smooth_every=1, triangulate=False, model=model,
                            **profile_thresholds(rig.calibration.sensor_profile))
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
