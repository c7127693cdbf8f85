"""Measuring a job on a cloud: anchors first, then each tool in its anchor's frame, and
the verdicts (docs/measure.md)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from stripescan.measure.cloud import Cloud, MeasureError, Pose, profile
from stripescan.measure.job import TOOLS, Job, section_of
from stripescan.measure.result import Measurement, unit_of, verdict
from stripescan.measure.width import binned

PROFILE_BINS = 1000
"""A drawn section's profile has at most about this many bins (0.05 mm at least)."""


@dataclass(frozen=True)
class ToolResult:
    """One tool's outcome: its values (empty on an error), their units, the points
    used, the verdict (None without a nominal or on an error) and the error; for the
    page's drawing only, what a section tool found on its profile (``marks``,
    :attr:`Measurement.marks`) and that profile (``profile``)."""

    name: str
    type: str
    values: dict[str, float]
    units: dict[str, str]
    points: int
    ok: bool | None
    error: str | None
    marks: tuple[dict[str, Any], ...] = ()
    profile: dict[str, Any] | None = None

    def to_dict(self, *, drawing: bool = False) -> dict[str, Any]:
        """The result's JSON; with ``drawing`` its marks and profile too."""
        out = {"name": self.name, "type": self.type, "values": self.values,
               "units": self.units, "points": self.points, "ok": self.ok,
               "error": self.error}
        if drawing:
            out.update(marks=list(self.marks), profile=self.profile)
        return out


def section_profile(cloud: Cloud, tool: Mapping[str, Any]) -> dict[str, Any] | None:
    """The profile of a tool's section in ``cloud`` (the tool's frame), averaged in
    bins of at least 0.05 mm (:data:`PROFILE_BINS` at most): ``{"along", "at_mm",
    "s_mm", "z_mm"}``; None for a tool without a section or where it holds no points."""
    if "section" not in tool:
        return None
    try:
        section = section_of(tool["section"])
        s, z = profile(cloud, section, min_points=2)
    except MeasureError:
        return None
    span = section.span_mm[1] - section.span_mm[0]
    bs, bz = binned(s, z, max(0.05, span / PROFILE_BINS))
    return {"along": section.along, "at_mm": section.at_mm,
            "s_mm": np.round(bs, 4).tolist(), "z_mm": np.round(bz, 4).tolist()}


def _limits(tool: Mapping[str, Any]) -> tuple[dict[str, float], dict[str, tuple[float, float]]]:
    """The tool's nominal and tolerance, checked: every nominal has a tolerance
    [lower, upper] with lower <= 0 <= upper."""
    nominal = tool.get("nominal", {})
    tolerance = tool.get("tolerance", {})
    if not isinstance(nominal, dict) or not isinstance(tolerance, dict):
        raise MeasureError("nominal and tolerance must be objects")
    nom: dict[str, float] = {}
    tol: dict[str, tuple[float, float]] = {}
    for key, value in nominal.items():
        if not isinstance(value, int | float) or isinstance(value, bool):
            raise MeasureError(f"nominal.{key}: must be a number")
        if key not in tolerance:
            raise MeasureError(f"nominal.{key} has no tolerance (tolerance.{key}: [lower, upper])")
        t = tolerance[key]
        if (not isinstance(t, list) or len(t) != 2
                or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in t)
                or not t[0] <= 0 <= t[1]):
            raise MeasureError(f"tolerance.{key}: must be [lower, upper] with lower <= 0 <= upper")
        nom[key] = float(value)
        tol[key] = (float(t[0]), float(t[1]))
    return nom, tol


class _Runner:
    """One job on one cloud: measures each tool once, anchors before their users."""

    def __init__(self, job: Job, cloud: Cloud) -> None:
        self.cloud = cloud
        self.tools = {t["name"]: t for t in job.tools}
        self.done: dict[str, tuple[Measurement | None, Pose, str | None]] = {}

    def frame(self, name: str, chain: tuple[str, ...]) -> Pose:
        """The part-frame pose a tool measures in: its anchor's found frame."""
        tool = self.tools[name]
        anchor = tool.get("anchor")
        if anchor is None:
            return Pose()
        if not isinstance(anchor, str) or anchor not in self.tools:
            raise MeasureError(f"anchor {anchor!r} not found: no tool of that name")
        if anchor in chain:
            raise MeasureError(f"anchor {anchor!r} not found: the anchors go round in a circle")
        found, pose, error = self.measure(anchor, (*chain, name))
        if found is None:
            raise MeasureError(f"anchor {anchor!r} not found: {error}")
        if found.pose is None:
            raise MeasureError(f"anchor {anchor!r} not found: a {self.tools[anchor]['type']} "
                               "tool is no anchor (edge and circle are)")
        return pose.child(found.pose.x_mm, found.pose.y_mm, found.pose.angle_rad)

    def measure(self, name: str,
                chain: tuple[str, ...] = ()) -> tuple[Measurement | None, Pose, str | None]:
        if name in self.done:
            return self.done[name]
        tool = self.tools[name]
        outcome: tuple[Measurement | None, Pose, str | None]
        try:
            kind = tool.get("type")
            if kind not in TOOLS:
                raise MeasureError(f"unknown tool type {kind!r} (known: {', '.join(sorted(TOOLS))})")
            pose = self.frame(name, chain)
            _limits(tool)
            found: Measurement | None = TOOLS[kind](self.cloud.in_frame(pose), tool)
            outcome = (found, pose, None)
        except MeasureError as exc:
            outcome = (None, Pose(), str(exc))
        self.done[name] = outcome
        return outcome

    def result(self, name: str) -> ToolResult:
        tool = self.tools[name]
        found, _, error = self.measure(name)
        kind = str(tool.get("type"))
        if found is None:
            return ToolResult(name, kind, {}, {}, 0, None, error)
        marks = found.marks
        bad = [k for k, v in found.values.items() if not math.isfinite(v)]
        if bad:
            return ToolResult(name, kind, {}, {}, found.points, None,
                              f"{', '.join(bad)}: not a finite number")
        nominal, tolerance = _limits(tool)
        unknown = [k for k in nominal if k not in found.values]
        if unknown:
            return ToolResult(name, kind, found.values, {}, found.points, None,
                              f"nominal.{unknown[0]}: a {kind} tool gives "
                              f"{', '.join(found.values)}", marks)
        return ToolResult(name, kind, found.values, {k: unit_of(k) for k in found.values},
                          found.points, verdict(found.values, nominal, tolerance), None, marks)

    def drawn(self, name: str) -> ToolResult:
        """:meth:`result` with the section's profile in the tool's frame."""
        found = self.result(name)
        _, pose, _ = self.measure(name)
        return replace(found, profile=section_profile(self.cloud.in_frame(pose),
                                                      self.tools[name]))


def run_job(job: Job, cloud: Cloud, *, drawing: bool = False) -> dict[str, Any]:
    """``{"job", "ok", "tools": [...]}``: each tool's :class:`ToolResult` as a dict, in
    the job's order; ``ok`` is True when every tool measured and none is NG. With
    ``drawing`` (the page's preview) each tool has its ``marks`` and ``profile``."""
    runner = _Runner(job, cloud)
    results = [(runner.drawn if drawing else runner.result)(t["name"]) for t in job.tools]
    ok = all(r.error is None and r.ok is not False for r in results)
    return {"job": job.name, "ok": ok,
            "tools": [r.to_dict(drawing=drawing) for r in results]}
