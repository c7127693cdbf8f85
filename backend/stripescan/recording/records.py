"""What one scan run is configured by and what it records."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import MISSING, dataclass, field, fields
from typing import Any, ClassVar, Literal, get_type_hints

import numpy as np
import numpy.typing as npt

from stripescan.control import DEFAULT_BAND_PX, DEFAULT_TARGET_PX
from stripescan.geometry import Calibration
from stripescan.store import read_csv_rows
from stripescan.stripe import CenterMethod

Mode = Literal["adaptive", "fixed", "multi_exposure"]
AswMethod = Literal["bpnn", "gf"]
OutOfBand = Literal["retake", "drop"]
StageKind = Literal["turntable", "linear"]
"""Where a run's part sits: on the turntable (a rotary run) or on the linear stage."""
RunStatus = Literal["finished", "aborted", "failed"]


@dataclass(frozen=True)
class ScanConfig:
    """One run's settings.

    Attributes:
        part: sample part name or manifest path.
        mode: "fixed" exposure, "adaptive" control, or "multi_exposure" (HDR: ``exposures``
            frames per profile, each column's point from its best-exposed frame).
        exposure_ms: the fixed exposure, the adaptive run's starting exposure, or the
            geometric centre of a multi-exposure run's exposures, ms.
        controller: controller name for adaptive runs ("linear" is the paper's eq. 13,
            "intensity" the auto-exposure baseline).
        step_mm: profile spacing in step mode (None: the part's default).
        speed_mm_s: continuous motion at this speed instead of steps (frames at the
            camera's rate); None for step mode.
        band_px: the ASW band of a valid frame, px.
        target_px: C_set, px.
        asw_method: ASW by the BPNN or by Gaussian fitting.
        interval: column sampling interval for the control's ASW, px.
        centres: centre extraction of effective frames ("gravity" or "steger").
        start_mm, stop_mm: scan range (None: the part's).
        adapt_speed: slow the stage for frames that need extra iterations, so that
            profile spacing stays near the set step (beyond the paper).
        label: free text for people.
        seed: noise seed of the simulated rig.
        max_frames: hard cap on frames.
        keep_frames: keep every raw frame (``frames/NNNNNN.png`` and
            ``frames/index.csv`` in the run folder) so the run can be replayed and
            reprocessed (:mod:`stripescan.scan.reprocess`).
        calibration: the calibration the run triangulates with, as the workstation
            names it: a calibration id, "rig" (the rig's own), or None (the rig's own
            when run outside the workstation; the workstation resolves None to its
            active calibration when it queues the run).
        exposures: multi_exposure only: frames (exposures) per profile, 2 to 5.
        exposure_ratio: multi_exposure only: the factor between consecutive exposures
            (log-spaced around ``exposure_ms``), at least 1.
        target_dn: the intensity controller's target gray level of the median of
            the lit columns' peaks (ControlConfig.peak_percentile), DN.
        out_of_band: what an adaptive run under an ASW controller does with a frame
            whose ASW is out of the band: "retake" (step mode: the profile is taken
            again at the controller's next exposure at the same position, at most
            ``retakes`` times, and the last take's centres are kept, flagged, so the
            profile is no hole; continuous mode: its centres are kept, flagged) or
            "drop" (the paper's effective images only, sec. 6.5: the frame gives no
            points). Fixed, intensity and multi-exposure runs use every frame anyway.
        retakes: the most retakes of one profile under "retake" in step mode.
        step_deg, start_deg, stop_deg: a turntable run's angle step and range, deg
            (None: the part's step, else 1.8 deg, and a full turn from 0); its frames'
            ``stage_mm`` are plate angles in degrees (:mod:`stripescan.scan.rotary`).
        stage: where the part sits: "turntable" or "linear" (None: where the part's
            manifest puts it; "linear" scans a turntable part's top on the linear stage).
    """

    part: str
    mode: Mode = "adaptive"
    exposure_ms: float = 2.0
    controller: str = "linear"
    step_mm: float | None = None
    speed_mm_s: float | None = None
    band_px: tuple[float, float] = DEFAULT_BAND_PX
    target_px: float = DEFAULT_TARGET_PX
    asw_method: AswMethod = "bpnn"
    interval: int = 10
    start_mm: float | None = None
    stop_mm: float | None = None
    adapt_speed: bool = False
    label: str | None = None
    seed: int = 0
    max_frames: int = 20000
    centres: CenterMethod = "gravity"
    keep_frames: bool = False
    calibration: str | None = None
    exposures: int = 3
    exposure_ratio: float = 4.0
    target_dn: float = 220.0
    out_of_band: OutOfBand = "retake"
    retakes: int = 3
    step_deg: float | None = None
    start_deg: float | None = None
    stop_deg: float | None = None
    stage: StageKind | None = None


def scan_config_from_dict(data: Mapping[str, Any]) -> ScanConfig:
    """The ScanConfig of a stored run's config (report.json's ``config``, the API's
    stored config): unknown keys (e.g. ``faults``) left out, ``band_px`` as a tuple.

    Raises:
        TypeError: ``part`` is missing.
    """
    values = {k: v for k, v in data.items() if k in ScanConfig.__dataclass_fields__}
    if "band_px" in values:
        values["band_px"] = tuple(values["band_px"])
    return ScanConfig(**values)


def _doc(description: str) -> dict[str, str]:
    """A field's metadata: its description, for people and for the API's schemas."""
    return {"description": description}


@dataclass(frozen=True)
class FrameRecord:
    """One frame of a run: a row of frames.csv, a frame of ``/trace``, the numbers of a
    websocket ``frame`` message.

    The one declaration of a frame's fields: the CSV columns (:attr:`CSV_FIELDS`), the
    frames.csv reader (:meth:`from_csv_row`) and the API's frame schemas
    (``stripescan.schemas.scans``) all derive from these dataclass fields; each field's
    description is its ``metadata["description"]``.
    """

    index: int = field(metadata=_doc("frame number in the run, from 0"))
    time_s: float = field(metadata=_doc("rig clock time since the run's start, s"))
    stage_mm: float = field(metadata=_doc("stage position, mm (a turntable's angle, deg)"))
    exposure_ms: float = field(metadata=_doc("exposure the frame was taken with, ms"))
    asw_px: float | None = field(
        metadata=_doc("average stripe width, px; null: no effective column")
    )
    valid: bool = field(metadata=_doc(
        "its ASW lay within the band [lo, hi] (an effective image, paper sec. 6.5), in "
        "every mode; R_in counts the frames that are not (eq. 15)"
    ))
    effective_columns: int = field(
        metadata=_doc("columns with a centre (max >= theta_g, width <= theta_w)")
    )
    points: int = field(metadata=_doc("points this frame added"))
    next_exposure_ms: float = field(
        metadata=_doc("exposure the controller chose for the next frame, ms")
    )
    in_band: bool = field(default=False, metadata=_doc(
        "the same as valid (the older column name, kept for the files and clients that "
        "read it)"
    ))
    used: bool = field(default=False, metadata=_doc(
        "its centres became points (R_eff's N_val counts these frames, eq. 14): under an "
        "ASW controller (linear, secant) the valid frames; in fixed and intensity-controlled "
        "runs every frame with centres; in multi-exposure runs the frames that gave at "
        "least one of their profile's points"
    ))
    kept_out_of_band: bool = field(default=False, metadata=_doc(
        "an ASW-controlled frame out of the band whose centres were kept as points all the "
        "same (out_of_band 'retake': a profile's last take, or any frame in continuous "
        "motion), flagged so that the profile is no hole"
    ))

    CSV_FIELDS: ClassVar[tuple[str, ...]]
    """The frames.csv columns, in order: the dataclass fields (set below the class)."""

    def to_dict(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in self.CSV_FIELDS}

    def csv_row(self) -> list[Any]:
        """The frames.csv row: booleans as 0/1, a missing value as an empty cell."""
        return [("" if v is None else (int(v) if isinstance(v, bool) else v))
                for v in (getattr(self, k) for k in self.CSV_FIELDS)]

    @classmethod
    def from_csv_row(cls, row: Mapping[str, str | None]) -> FrameRecord:
        """The record of a frames.csv row (what :meth:`csv_row` wrote, as text).

        A column missing from an older file takes the field's default. A file
        without the ``used`` column was written when ``valid`` meant "its centres
        became points": that column is read as ``used``, and ``valid`` as the file's
        ``in_band`` where it has one.

        Raises:
            KeyError: a column without a default is missing.
            ValueError: a cell does not parse as its field's type.
        """
        values: dict[str, Any] = {}
        for f in fields(cls):
            text = row.get(f.name)
            if text is None:
                if f.default is MISSING:
                    raise KeyError(f.name)
                continue
            values[f.name] = _CSV_PARSERS[f.name](text)
        if row.get("used") is None:
            values["used"] = values["valid"]
            values["valid"] = values.get("in_band", values["valid"])
        values["in_band"] = values["valid"]
        return cls(**values)


FrameRecord.CSV_FIELDS = tuple(f.name for f in fields(FrameRecord))


def _csv_optional_float(text: str) -> float | None:
    if text.strip() in ("", "None", "nan", "NaN"):
        return None
    value = float(text)
    return value if math.isfinite(value) else None


def _csv_bool(text: str) -> bool:
    return text.strip().lower() in ("1", "true", "yes")


_PARSERS_BY_TYPE: dict[Any, Callable[[str], Any]] = {
    int: int,
    float: float,
    bool: _csv_bool,
    float | None: _csv_optional_float,
}
"""How a frames.csv cell of each field type is read back (the inverse of csv_row)."""


def _csv_parsers() -> dict[str, Callable[[str], Any]]:
    hints = get_type_hints(FrameRecord)
    parsers = {}
    for f in fields(FrameRecord):
        if hints[f.name] not in _PARSERS_BY_TYPE:
            raise TypeError(f"FrameRecord.{f.name}: no frames.csv parser for {hints[f.name]}")
        parsers[f.name] = _PARSERS_BY_TYPE[hints[f.name]]
    return parsers


_CSV_PARSERS = _csv_parsers()


def read_frames_csv(data: bytes) -> list[dict[str, Any]]:
    """The frame records (as dicts) of a (possibly still growing) ``frames.csv``.

    A last line without its newline is being written and is left out; so is any
    row that does not parse.
    """
    records: list[dict[str, Any]] = []
    for row in read_csv_rows(data):
        try:
            records.append(FrameRecord.from_csv_row(row).to_dict())
        except (KeyError, TypeError, ValueError):
            continue
    return records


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
        calibration: the rig's calibration the frame was triangulated with (None:
            not given), e.g. for the live profile of a frame that gave no points.
    """

    record: FrameRecord
    image: npt.NDArray[np.uint8]
    center_cols: npt.NDArray[np.int64]
    center_rows: npt.NDArray[np.float64]
    new_points: npt.NDArray[np.float64]
    progress: float
    total_points: int
    calibration: Calibration | None = None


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
