"""Scan runs: the loop, run records, metrics, Ta/Tb and comparisons (paper sec. 6.3-6.5)."""

from stripescan.scan.engine import measure_frame, report, run_scan, write_outputs
from stripescan.scan.metrics import r_eff, r_in, run_metrics, truth_errors
from stripescan.scan.records import (
    FrameEvent,
    FrameRecord,
    Mode,
    ScanConfig,
    ScanResult,
    read_frames_csv,
)
from stripescan.scan.settle import find_ta_tb, settle_exposure

__all__ = [
    "FrameEvent",
    "FrameRecord",
    "Mode",
    "ScanConfig",
    "ScanResult",
    "find_ta_tb",
    "measure_frame",
    "r_eff",
    "r_in",
    "read_frames_csv",
    "report",
    "run_metrics",
    "run_scan",
    "settle_exposure",
    "truth_errors",
    "write_outputs",
]
