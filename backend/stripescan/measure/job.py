"""Jobs: a part, its scan settings and its tools with nominals and tolerances, measured
on a cloud (docs/measure.md gives the format).

``parse_job`` checks what the whole job needs (an object with a name, a part and a
list of named tools); everything else is checked per tool when it runs, so one bad
tool gives its own error and the others still measure.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from stripescan.measure.angle import measure_angle
from stripescan.measure.circle import measure_circle
from stripescan.measure.cloud import Cloud, MeasureError, Region, Section
from stripescan.measure.edge import measure_edge
from stripescan.measure.flatness import measure_flatness
from stripescan.measure.gap_flush import measure_gap_flush
from stripescan.measure.groove import measure_groove
from stripescan.measure.height import measure_height
from stripescan.measure.result import Measurement
from stripescan.measure.step import measure_step
from stripescan.measure.volume import measure_volume
from stripescan.measure.width import measure_width


class JobError(ValueError):
    """The job as a whole cannot be read (the message says what is wrong)."""


@dataclass(frozen=True)
class Job:
    """A job file's content.

    Attributes:
        name: the job's name.
        part: the part it inspects.
        scan: the scan settings (the API's ScanCreate fields, ``part`` aside).
        tools: the tools as written (each a dict with at least ``name`` and ``type``).
    """

    name: str
    part: str
    scan: dict[str, Any]
    tools: list[dict[str, Any]]

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "part": self.part, "scan": self.scan, "tools": self.tools}


def parse_job(data: Any) -> Job:
    """The job of parsed JSON.

    Raises:
        JobError: not an object; ``name``, ``part`` or ``tools`` missing or of the wrong
            type; a tool that is not an object with a string ``name``; two tools of one
            name.
    """
    if not isinstance(data, dict):
        raise JobError("a job must be a JSON object")
    for key in ("name", "part"):
        if not isinstance(data.get(key), str) or not data[key]:
            raise JobError(f"job.{key}: a non-empty string is required")
    scan = data.get("scan", {})
    if not isinstance(scan, dict):
        raise JobError("job.scan: must be an object (ScanCreate fields)")
    tools = data.get("tools")
    if not isinstance(tools, list):
        raise JobError("job.tools: a list of tools is required")
    names: set[str] = set()
    for i, tool in enumerate(tools):
        if not isinstance(tool, dict) or not isinstance(tool.get("name"), str) \
                or not tool["name"]:
            raise JobError(f"job.tools[{i}]: must be an object with a non-empty string name")
        if tool["name"] in names:
            raise JobError(f"job.tools[{i}]: the name {tool['name']!r} is taken")
        names.add(tool["name"])
    return Job(name=data["name"], part=data["part"], scan=dict(scan), tools=list(tools))


# -- reading a tool's geometry ----------------------------------------------------------


def _pair(value: Any, where: str) -> tuple[float, float]:
    if (not isinstance(value, list | tuple) or len(value) != 2
            or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)):
        raise MeasureError(f"{where}: must be [lo, hi], two numbers")
    lo, hi = float(value[0]), float(value[1])
    if not lo < hi:
        raise MeasureError(f"{where}: lo must be below hi, got [{lo:g}, {hi:g}]")
    return lo, hi


def _number(value: Any, where: str) -> float:
    if not isinstance(value, int | float) or isinstance(value, bool):
        raise MeasureError(f"{where}: must be a number")
    return float(value)


def region_of(value: Any, where: str = "region") -> Region:
    """A region of its JSON ``{"x_mm": [lo, hi], "y_mm": [lo, hi]}``."""
    if not isinstance(value, dict):
        raise MeasureError(f"{where}: must be an object with x_mm and y_mm")
    return Region(x_mm=_pair(value.get("x_mm"), f"{where}.x_mm"),
                  y_mm=_pair(value.get("y_mm"), f"{where}.y_mm"))


def section_of(value: Any, where: str = "section") -> Section:
    """A section of its JSON: ``{"y_mm": v, "x_mm": [lo, hi]}`` across the line or
    ``{"x_mm": v, "y_mm": [lo, hi]}`` along the scan; ``band_mm`` optional."""
    if not isinstance(value, dict):
        raise MeasureError(f"{where}: must be an object")
    along = isinstance(value.get("x_mm"), int | float) and not isinstance(value["x_mm"], bool)
    at_key, span_key = ("x_mm", "y_mm") if along else ("y_mm", "x_mm")
    at = _number(value.get(at_key), f"{where}.{at_key}")
    span = _pair(value.get(span_key), f"{where}.{span_key}")
    band = _number(value.get("band_mm", 1.0 if not along else 0.5), f"{where}.band_mm")
    if not band > 0:
        raise MeasureError(f"{where}.band_mm: must be positive")
    return Section(at_mm=at, span_mm=span, along=along, band_mm=band)


def _regions(tool: Mapping[str, Any], n: int) -> list[Region]:
    regions = tool.get("regions")
    if not isinstance(regions, list) or len(regions) != n:
        raise MeasureError(f"regions: {n} regions are required")
    return [region_of(r, f"regions[{i}]") for i, r in enumerate(regions)]


def _level(tool: Mapping[str, Any]) -> float | None:
    return None if tool.get("level_mm") is None else _number(tool["level_mm"], "level_mm")


def _step(cloud: Cloud, tool: Mapping[str, Any]) -> Measurement:
    ref, tgt = _regions(tool, 2)
    at = None if tool.get("at_mm") is None else _pair_point(tool["at_mm"])
    return measure_step(cloud, ref, tgt, at_mm=at)


def _pair_point(value: Any) -> tuple[float, float]:
    if not isinstance(value, list) or len(value) != 2:
        raise MeasureError("at_mm: must be [x, y]")
    return _number(value[0], "at_mm[0]"), _number(value[1], "at_mm[1]")


def _angle(cloud: Cloud, tool: Mapping[str, Any]) -> Measurement:
    axis = tool.get("axis")
    if axis not in ("x", "y"):
        raise MeasureError('axis: must be "x" or "y"')
    if "section" in tool:
        return measure_angle(cloud, axis=axis, section=section_of(tool["section"]))
    return measure_angle(cloud, axis=axis, region=region_of(tool.get("region")))


def _volume(cloud: Cloud, tool: Mapping[str, Any]) -> Measurement:
    cell = _number(tool.get("cell_mm", 0.2), "cell_mm")
    if not cell > 0:
        raise MeasureError("cell_mm: must be positive")
    if "regions" in tool:
        region, reference = _regions(tool, 2)
        return measure_volume(cloud, region, reference=reference, cell_mm=cell)
    plane = _number(tool.get("plane_z_mm", 0.0), "plane_z_mm")
    return measure_volume(cloud, region_of(tool.get("region")), plane_z_mm=plane, cell_mm=cell)


TOOLS: dict[str, Callable[[Cloud, Mapping[str, Any]], Measurement]] = {
    "height": lambda c, t: measure_height(c, region_of(t.get("region"))),
    "step": _step,
    "width": lambda c, t: measure_width(c, section_of(t.get("section")), level_mm=_level(t)),
    "groove": lambda c, t: measure_groove(c, section_of(t.get("section"))),
    "gap_flush": lambda c, t: measure_gap_flush(c, section_of(t.get("section"))),
    "angle": _angle,
    "flatness": lambda c, t: measure_flatness(c, region_of(t.get("region"))),
    "circle": lambda c, t: measure_circle(c, region_of(t.get("region")), level_mm=_level(t)),
    "volume": _volume,
    "edge": lambda c, t: measure_edge(c, region_of(t.get("region")), level_mm=_level(t)),
}
"""Each tool type and how its JSON becomes a call of its pure function."""
