"""Inspection: measurement tools on a run's cloud, with nominals, tolerances and OK/NG,
and jobs that hold them (docs/measure.md).

The tools are pure functions of a :class:`Cloud` (one module a tool); :func:`run_job`
measures a :class:`Job` (anchors first); :func:`read_cloud` reads a run's cloud.
"""

from stripescan.measure.cloud import Cloud, MeasureError, Pose, Region, Section
from stripescan.measure.files import read_cloud
from stripescan.measure.job import TOOLS, Job, JobError, parse_job
from stripescan.measure.result import Measurement, unit_of, verdict
from stripescan.measure.run import ToolResult, run_job

__all__ = ["TOOLS", "Cloud", "Job", "JobError", "MeasureError", "Measurement", "Pose",
           "Region", "Section", "ToolResult", "parse_job", "read_cloud", "run_job", "unit_of",
           "verdict"]
