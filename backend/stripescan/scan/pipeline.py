"""One frame through the sensor's processing: the seam every run path shares.

:func:`process_frame` is a pure step ``(frame, state) -> (outcome, state)``: it
measures the frame's ASW (paper sec. 3), steps the exposure controller (sec. 5),
decides whether the frame is an effective image (sec. 6.5), extracts the centres
of an effective frame and triangulates them (sec. 2), and writes the frame's
record. It never captures, moves, sleeps or writes: the scan loop
(:mod:`stripescan.scan.engine`), Ta/Tb settling (:mod:`stripescan.scan.settle`)
and the set-point sweep (:mod:`stripescan.scan.setpoint`) are short loops that
feed it frames from a :class:`stripescan.devices.Rig`.

A frame is *valid* when its ASW lies in the band (the paper's effective image,
sec. 6.5), in every mode; it is *used* when its centres become points: the valid
frames under an ASW controller (and an out-of-band frame the scan loop asks to keep,
flagged ``kept_out_of_band``: a profile's last take), every frame with centres in fixed
and intensity-controlled runs (their out-of-band frames are used but invalid).

A frame that is no stripe image at all (a corrupted transfer: most of its pixels
lit) is recorded as invalid and counted; it gives no points and the controller
does not see it, so a run goes on unharmed.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import numpy.typing as npt

from stripescan.control import ControlConfig, Controller, ControlState, Measurement, classify
from stripescan.devices.protocols import Frame
from stripescan.geometry import Calibration, SensorProfile, triangulate
from stripescan.recording.records import FrameRecord, Mode
from stripescan.stripe import (
    THETA_G,
    THETA_W_PX,
    BpnnModel,
    CenterMethod,
    WidthMethod,
    extract_centers,
    measure_asw,
    measure_wide_asw,
)
from stripescan.stripe.asw import WIDE_MAX_HALF_WINDOW
from stripescan.stripe.smoothness import Smoothness, smoothness

MAX_LIT_FRACTION = 0.5
"""A stripe image has a dark background: a laser line lights a few % of its pixels
(under 4 % in every sample part at the longest exposure). A frame with more than
this fraction of its pixels at or above THETA_G is corrupt (random noise: ~73 %)."""

_NO_COLUMNS = np.zeros(0, dtype=np.int64)
_NO_ROWS = np.zeros(0, dtype=np.float64)
_NO_POINTS = np.zeros((0, 3), dtype=np.float64)


@dataclass(frozen=True)
class PipelineConfig:
    """How frames are processed.

    Attributes:
        mode: "adaptive" (the controller sets the next exposure; under an ASW
            controller only frames with their ASW in the band give points, under the
            intensity controller every frame with centres), "fixed" (every frame
            with centres gives points) or "multi_exposure" (each frame as in "fixed";
            :mod:`stripescan.scan.multiexposure` then merges a profile's frames).
        control: the controller's band, set point and limits.
        asw_method: ASW by the BPNN or by Gaussian fitting.
        interval: column sampling interval of the control's ASW, px.
        centres: how the centres of an effective frame are found (centre of
            gravity, or Steger's Hessian method).
        smooth_every: measure the centre line's smoothness (MLS AVR, paper Table 2)
            on every n-th effective frame (0: never).
        triangulate: turn centres into points (False for sweeps that need only
            the image measurements).
        model: the BPNN, loaded once by the caller (None: the shipped weights).
        theta_g: least peak gray of an effective column, DN (the sensor profile's;
            default the paper's 70).
        theta_w_px: widest profile (BPNN C_v) that gives a centre, px (the profile's;
            default the paper's 25; an import of stripes wider
            than the BPNN's window sets its own, :mod:`stripescan.scan.turntable`).
        wide_half_window: the largest half window of the wide-window GF ASW of
            bright frames, px (at least the profile's width window).
    """

    mode: Mode = "adaptive"
    control: ControlConfig = field(default_factory=ControlConfig)
    asw_method: WidthMethod = "bpnn"
    interval: int = 10
    centres: CenterMethod = "gravity"
    smooth_every: int = 4
    triangulate: bool = True
    model: BpnnModel | None = None
    theta_g: float = THETA_G
    theta_w_px: float = THETA_W_PX
    wide_half_window: int = WIDE_MAX_HALF_WINDOW


def profile_thresholds(profile: SensorProfile | None) -> dict[str, Any]:
    """The :class:`PipelineConfig` fields a sensor profile sets (empty for None: the
    defaults, today's constants): theta_g, theta_w and the wide ASW's window."""
    if profile is None:
        return {}
    return {"theta_g": profile.theta_g_dn, "theta_w_px": profile.theta_w_px,
            "wide_half_window": max(WIDE_MAX_HALF_WINDOW, profile.half_window_px)}


@dataclass(frozen=True)
class PipelineState:
    """What the pipeline carries from one frame to the next.

    Attributes:
        control: the controller's state.
        exposure_ms: the exposure the next frame should be taken with, ms.
        index: the next frame's number in the run, from 0.
        t0_s: the rig clock time of the run's first frame, s (None before it).
    """

    control: ControlState
    exposure_ms: float
    index: int = 0
    t0_s: float | None = None


@dataclass(frozen=True)
class FrameOutcome:
    """What one frame gave.

    Attributes:
        record: its row of frames.csv.
        measurement: what the frame measured (None for a corrupt frame); adaptive
            runs' controllers learn from it.
        corrupt: the frame was no stripe image.
        center_cols: (K,) int64 columns of its centres (effective frames only).
        center_rows: (K,) float64 their sub-pixel rows.
        points: (K, 3) float64 their points, part frame, mm.
        intensity: (K,) uint8 the image's gray level at each centre.
        smoothness: the centre line's smoothness, when it was measured.
        center_widths_px: (K,) float64 the BPNN width C_v of each centre's column, px.
        center_peaks_dn: (K,) uint8 the brightest gray of each centre's column, DN.
    """

    record: FrameRecord
    measurement: Measurement | None
    corrupt: bool
    center_cols: npt.NDArray[np.int64]
    center_rows: npt.NDArray[np.float64]
    points: npt.NDArray[np.float64]
    intensity: npt.NDArray[np.uint8]
    smoothness: Smoothness | None = None
    center_widths_px: npt.NDArray[np.float64] = field(default_factory=lambda: _NO_ROWS)
    center_peaks_dn: npt.NDArray[np.uint8] = field(
        default_factory=lambda: np.zeros(0, dtype=np.uint8))


def initial_state(controller: Controller, exposure_ms: float) -> PipelineState:
    """The pipeline before the first frame, taken at ``exposure_ms`` (clamped to the
    controller's exposure limits)."""
    lo, hi = controller.config.exposure_limits_ms
    return PipelineState(control=controller.initial_state(exposure_ms),
                         exposure_ms=float(min(max(exposure_ms, lo), hi)))


def measure_frame(image: npt.NDArray[np.uint8], exposure_ms: float, *, config: ControlConfig,
                  method: WidthMethod = "bpnn", interval: int = 10,
                  wide: bool = True, model: BpnnModel | None = None,
                  theta_g: float = THETA_G,
                  wide_half_window: int = WIDE_MAX_HALF_WINDOW) -> Measurement:
    """What the controller learns from one frame.

    The ASW at the sampling interval (BPNN by default), the share of the lit
    sampled columns whose peak is saturated, every column's peak (what the
    intensity controller reads), and, when ``wide`` and the
    controller would call the frame "bright" (its ASW above theta_w), the ASW on
    a window wide enough for the whole stripe
    (:func:`stripescan.stripe.measure_wide_asw`, a few ms). Pass
    ``wide=controller.uses_wide_asw``. ``model``: the BPNN (None: the shipped one).
    ``theta_g``: least peak of an effective column, DN; ``wide_half_window``: the
    wide ASW's largest half window, px.
    """
    asw = measure_asw(image, method=method, interval=interval, model=model,
                      theta_g=theta_g).asw
    column_peaks = image.max(axis=0)
    peaks = column_peaks[::interval]
    lit = peaks >= theta_g
    sat = float(np.mean(peaks[lit] >= 255)) if lit.any() else 0.0
    m = Measurement(asw_px=asw, exposure_ms=exposure_ms, saturated_fraction=sat,
                    column_peaks_dn=column_peaks)
    if wide and classify(m, config) == "bright":
        m = replace(m, wide_asw_px=measure_wide_asw(
            image, interval=interval, theta_g=theta_g, max_half_window=wide_half_window).asw)
    return m


def is_corrupt(image: npt.NDArray[np.uint8], *, theta_g: float = THETA_G) -> bool:
    """True when an (H, W) frame cannot be a stripe image (most pixels at or above
    ``theta_g``; sampled every 4th row and column)."""
    sample = image[::4, ::4]
    return bool(np.count_nonzero(sample >= theta_g) > MAX_LIT_FRACTION * sample.size)


def process_frame(frame: Frame, state: PipelineState, *, controller: Controller,
                  calibration: Calibration, config: PipelineConfig,
                  keep_out_of_band: bool = False) -> tuple[FrameOutcome, PipelineState]:
    """One frame: measure, control, validity, centres, points, record (module doc).

    Args:
        frame: the camera frame, taken at ``state.exposure_ms`` (or what the camera
            made of it: the record keeps the frame's own exposure).
        state: the pipeline's state before this frame.
        controller: the exposure controller of adaptive runs (also given for fixed
            runs, where it is not stepped).
        calibration: the sensor's calibration, for triangulation.
        config: how frames are processed.
        keep_out_of_band: under an ASW controller, use this frame's centres even when
            its ASW is out of the band (flagged ``kept_out_of_band``): the last take of
            a profile (ScanConfig.out_of_band "retake").

    Returns:
        The frame's outcome and the state for the next frame.
    """
    t0 = frame.timestamp_s if state.t0_s is None else state.t0_s
    corrupt = is_corrupt(frame.image, theta_g=config.theta_g)
    measurement, asw_px, control_state, next_ms = (
        (None, None, state.control, state.exposure_ms) if corrupt
        else _measure(frame, state, controller, config))
    lo, hi = config.control.band_px
    in_band = asw_px is not None and lo <= asw_px <= hi
    by_band = config.mode == "adaptive" and controller.selects_by_band
    kept = by_band and keep_out_of_band and asw_px is not None and not in_band
    use = (in_band or kept) if by_band else asw_px is not None
    cols, rows, points, widths, smooth = _NO_COLUMNS, _NO_ROWS, _NO_POINTS, _NO_ROWS, None
    if use:
        cols, rows, points, widths = _centres(frame, calibration, config)
        every = config.smooth_every
        if every and cols.size >= 10 and state.index % every == 0:
            s = smoothness(cols, rows)
            smooth = s if np.isfinite(s.avr_px) else None
    intensity = frame.image[np.clip(np.rint(rows).astype(np.int64), 0,
                                    frame.image.shape[0] - 1), cols]
    record = FrameRecord(
        index=state.index, time_s=round(frame.timestamp_s - t0, 6),
        stage_mm=round(frame.stage_mm, 6), exposure_ms=round(frame.exposure_ms, 6),
        asw_px=None if asw_px is None else round(float(asw_px), 4), valid=bool(in_band),
        effective_columns=int(cols.size), points=int(points.shape[0]),
        next_exposure_ms=round(float(next_ms), 6), in_band=bool(in_band), used=bool(use),
        kept_out_of_band=bool(kept))
    outcome = FrameOutcome(record=record, measurement=measurement, corrupt=corrupt,
                           center_cols=cols, center_rows=rows, points=points,
                           intensity=intensity, smoothness=smooth, center_widths_px=widths,
                           center_peaks_dn=frame.image.max(axis=0)[cols])
    return outcome, PipelineState(control=control_state, exposure_ms=float(next_ms),
                                  index=state.index + 1, t0_s=t0)


def _measure(frame: Frame, state: PipelineState, controller: Controller, config: PipelineConfig,
             ) -> tuple[Measurement | None, float | None, ControlState, float]:
    """(measurement, ASW, controller state, next exposure) of a stripe image; fixed
    runs measure it too (the controller is not stepped)."""
    adaptive = config.mode == "adaptive"
    m = measure_frame(frame.image, frame.exposure_ms, config=config.control,
                      method=config.asw_method, interval=config.interval,
                      wide=adaptive and controller.uses_wide_asw, model=config.model,
                      theta_g=config.theta_g, wide_half_window=config.wide_half_window)
    if not adaptive:
        return m, m.asw_px, state.control, state.exposure_ms
    control_state, next_ms = controller.step(state.control, m)
    return m, m.asw_px, control_state, next_ms


def _centres(frame: Frame, calibration: Calibration, config: PipelineConfig,
             ) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64], npt.NDArray[np.float64],
                        npt.NDArray[np.float64]]:
    """Centres of an effective frame and their finite points (columns, rows, points,
    widths)."""
    centers = extract_centers(frame.image, method=config.centres, model=config.model,
                              theta_g=config.theta_g, theta_w=config.theta_w_px)
    cols, rows, widths = centers.columns, centers.rows, centers.widths
    if not config.triangulate or not cols.size:
        return cols, rows, _NO_POINTS, widths
    points = triangulate(cols, rows, calibration, frame.stage_mm)
    keep = np.all(np.isfinite(points), axis=1)
    return cols[keep], rows[keep], points[keep], widths[keep]


class PointCloud:
    """The points of a run as they come, frame by frame, with their properties.

    ``properties()`` has, per point, the frame's ASW (px, float32), exposure (ms,
    float32), the gray level at the centre (uint8), the frame index (int32) and the
    camera column of its centre (int32; with the frame's stage position it names the
    point's (profile, column), on which two runs' errors are matched).
    Stacking happens only when asked (stacking every frame would be quadratic).
    """

    PROPERTIES = ("asw_px", "exposure_ms", "intensity", "frame", "column")

    def __init__(self) -> None:
        self._points: list[npt.NDArray[np.float64]] = []
        self._props: dict[str, list[npt.NDArray[Any]]] = {k: [] for k in self.PROPERTIES}
        self.count = 0

    def add(self, outcome: FrameOutcome) -> None:
        """Add a frame's points (nothing for a frame without points)."""
        n = int(outcome.points.shape[0])
        if not n:
            return
        r = outcome.record
        asw = np.nan if r.asw_px is None else r.asw_px
        self._points.append(outcome.points)
        self._props["asw_px"].append(np.full(n, asw, dtype=np.float32))
        self._props["exposure_ms"].append(np.full(n, r.exposure_ms, dtype=np.float32))
        self._props["intensity"].append(outcome.intensity)
        self._props["frame"].append(np.full(n, r.index, dtype=np.int32))
        self._props["column"].append(np.asarray(outcome.center_cols, dtype=np.int32))
        self.count += n

    def last_properties(self) -> dict[str, npt.NDArray[Any]]:
        """The properties of the points the last :meth:`add` added (empty arrays when
        it added none)."""
        if not self._points:
            return {k: np.zeros(0) for k in self.PROPERTIES}
        return {k: v[-1] for k, v in self._props.items()}

    def points(self) -> npt.NDArray[np.float64]:
        """(N, 3) float64 all points so far, part frame, mm."""
        return np.concatenate(self._points) if self._points else np.zeros((0, 3))

    def properties(self) -> dict[str, npt.NDArray[Any]]:
        """Per-point (N,) arrays, in the order of :meth:`points`."""
        return {k: (np.concatenate(v) if v else np.zeros(0)) for k, v in self._props.items()}
