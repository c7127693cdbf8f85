"""What one scan run is configured by and what it records."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

Mode = Literal["adaptive", "fixed"]
AswMethod = Literal["bpnn", "gf"]
RunStatus = Literal["finished", "aborted", "failed"]


@dataclass(frozen=True)
class ScanConfig:
    """One run's settings.

    Attributes:
        part: sample part name or manifest path.
        mode: "fixed" exposure or "adaptive" control.
        exposure_ms: the fixed exposure, or the adaptive run's starting exposure, ms.
        controller: controller name for adaptive runs ("linear" is the paper's eq. 13).
        step_mm: profile spacing in step mode (None: the part's default).
        speed_mm_s: continuous motion at this speed instead of steps (frames at the
            camera's rate); None for step mode.
        band_px: the ASW band of a valid frame, px.
        target_px: C_set, px.
        asw_method: ASW by the BPNN or by Gaussian fitting.
        interval: column sampling interval for the control's ASW, px.
        start_mm, stop_mm: scan range (None: the part's).
        adapt_speed: slow the stage for frames that need extra iterations, so that
            profile spacing stays near the set step (beyond the paper).
        label: free text for people.
        seed: noise seed of the simulated rig.
        max_frames: hard cap on frames.
    """

    part: str
    mode: Mode = "adaptive"
    exposure_ms: float = 2.0
    controller: str = "linear"
    step_mm: float | None = None
    speed_mm_s: float | None = None
    band_px: tuple[float, float] = (8.0, 12.0)
    target_px: float = 10.0
    asw_method: AswMethod = "bpnn"
    interval: int = 10
    start_mm: float | None = None
    stop_mm: float | None = None
    adapt_speed: bool = False
    label: str | None = None
    seed: int = 0
    max_frames: int = 20000


@dataclass(frozen=True)
class FrameRecord:
    """One frame of a run (a row of frames.csv).

    Attributes:
        index: frame number in the run, from 0.
        time_s: rig clock time since the run's start, s.
        stage_mm: stage position, mm.
        exposure_ms: exposure the frame was taken with, ms.
        asw_px: its average stripe width, px (None: no effective column).
        valid: the frame's centres became points: for adaptive runs, its ASW was
            within the band (an effective image, paper sec. 6.5); for fixed runs,
            every frame with centres (the traditional scan uses them all).
        effective_columns: columns with a centre (max >= theta_g, width <= theta_w).
        points: points this frame added.
        next_exposure_ms: exposure the controller chose for the next frame, ms.
        in_band: the ASW lies in the band (for fixed runs too, where every frame
            with centres is used).
    """

    index: int
    time_s: float
    stage_mm: float
    exposure_ms: float
    asw_px: float | None
    valid: bool
    effective_columns: int
    points: int
    next_exposure_ms: float
    in_band: bool = False

    CSV_FIELDS = ("index", "time_s", "stage_mm", "exposure_ms", "asw_px", "valid",
                  "effective_columns", "points", "next_exposure_ms", "in_band")

    def to_dict(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in self.CSV_FIELDS}

    def csv_row(self) -> list[Any]:
        """The frames.csv row: booleans as 0/1, a missing ASW as an empty cell."""
        return [("" if v is None else (int(v) if isinstance(v, bool) else v))
                for v in (getattr(self, k) for k in self.CSV_FIELDS)]


@dataclass(frozen=True)
class FrameEvent:
    """What a run tells its observer after each frame.

    Attributes:
        record: the frame's record.
        image: (H, W) uint8 the stripe image.
        center_cols: (K,) int columns of the frame's centres.
        center_rows: (K,) float64 their sub-pixel rows.
        new_points: (P, 3) float64 points this frame added, part frame, mm.
        progress: 0..1 along the scan range.
        total_points: points so far.
    """

    record: FrameRecord
    image: npt.NDArray[np.uint8]
    center_cols: npt.NDArray[np.int64]
    center_rows: npt.NDArray[np.float64]
    new_points: npt.NDArray[np.float64]
    progress: float
    total_points: int


@dataclass
class ScanResult:
    """A finished (or aborted, or failed) run.

    Attributes:
        config: what was asked.
        status: how it ended.
        error: the fault that ended it, if any.
        records: every frame.
        points: (N, 3) float64 part-frame points, mm.
        point_props: per-point (N,) arrays: asw_px, exposure_ms, intensity, frame.
        metrics: R_eff, R_in, in_band_fraction, truth errors, coverage, ... (see metrics.py).
        surface: the Delaunay surface of the points (None with fewer than 3), a
            ``stripescan.geometry.Surface``.
    """

    config: ScanConfig
    status: RunStatus
    error: str | None
    records: list[FrameRecord]
    points: npt.NDArray[np.float64]
    point_props: dict[str, npt.NDArray[Any]]
    metrics: dict[str, Any] = field(default_factory=dict)
    surface: Any = None
