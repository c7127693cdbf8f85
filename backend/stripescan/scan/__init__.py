"""Scan runs: the frame pipeline, the loop, records, metrics, Ta/Tb and comparisons
(paper sec. 6.3-6.5)."""

from stripescan.recording.outputs import report, write_json_atomic, write_outputs
from stripescan.recording.records import (
    FrameEvent,
    FrameRecord,
    Mode,
    ScanConfig,
    ScanResult,
    read_frames_csv,
)
from stripescan.scan.engine import run_scan
from stripescan.scan.metrics import r_eff, r_in, run_metrics, truth_errors
from stripescan.scan.motion import Motion, motion_plan, next_position
from stripescan.scan.pipeline import (
    FrameOutcome,
    PipelineConfig,
    PipelineState,
    PointCloud,
    initial_state,
    is_corrupt,
    measure_frame,
    process_frame,
)
from stripescan.scan.settle import find_ta_tb, settle_exposure

__all__ = [
    "FrameEvent",
    "FrameOutcome",
    "FrameRecord",
    "Mode",
    "Motion",
    "PipelineConfig",
    "PipelineState",
    "PointCloud",
    "ScanConfig",
    "ScanResult",
    "find_ta_tb",
    "initial_state",
    "is_corrupt",
    "measure_frame",
    "motion_plan",
    "next_position",
    "process_frame",
    "r_eff",
    "r_in",
    "read_frames_csv",
    "report",
    "run_metrics",
    "run_scan",
    "settle_exposure",
    "truth_errors",
    "write_json_atomic",
    "write_outputs",
]
