"""Write one inspection job per paper part (examples/jobs/<part>.json) with nominals
computed from the part's geometry, never from a scan.

Each tool's nominal is worked out here from the part's true surface (``Part.height``,
the analytic recipe or the rasterised mesh the simulator renders) on a fine grid, by
geometry written for this script (region means, least-squares planes, level crossings
of a profile, a circle fitted to a level's crossings), not by the measurement tools. The
tolerances are issue 26's bounds: heights and steps 10 um, widths 50 um, angles
0.1 deg, diameters 50 um, volumes 10 um of mean height over the region's area, the
flatness RMS of a flat area up to 30 um. ``stripescan study --job examples/jobs``
measures them on every scan of a study (docs/results.md, repeatability).
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from stripescan.parts import Part, load_part

HERE = Path(__file__).resolve().parent
CELL_MM = 0.05
"""Grid spacing of the nominals' integrals and fits, mm."""

SCANS: dict[str, dict[str, Any]] = {
    "mickey_mouse": {"mode": "fixed", "exposure_ms": 2.0},
    "aluminum_stamped": {"mode": "fixed", "exposure_ms": 2.0},
    "brown_convex": {"mode": "fixed", "exposure_ms": 2.0},
    "pink_concave": {"mode": "fixed", "exposure_ms": 2.0},
}
"""Each job's scan: a fixed 2.0 ms exposure at the study's 0.5 mm spacing over the
part's own range. 2.0 ms is the settled Ta of Mickey, the brown and the pink part
(docs/results.md); aluminium's Ta settles at 0.5 ms, where half the part gives no
stripe, so its job starts where the controllers start there (2.06 ms)."""

Box = tuple[tuple[float, float], tuple[float, float]]


def _grid(part: Part, box: Box) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    (x0, x1), (y0, y1) = box
    xs = np.arange(x0 + CELL_MM / 2, x1, CELL_MM)
    ys = np.arange(y0 + CELL_MM / 2, y1, CELL_MM)
    x, y = np.meshgrid(xs, ys)
    return x, y, part.height(x, y)


def mean_height(part: Part, box: Box) -> float:
    """The mean true height over a rectangle, mm."""
    return float(np.nanmean(_grid(part, box)[2]))


def plane(part: Part, box: Box) -> np.ndarray:
    """(c0, cx, cy) of the least-squares plane z = c0 + cx x + cy y through the true
    surface over a rectangle."""
    x, y, z = _grid(part, box)
    a = np.column_stack([np.ones(z.size), x.ravel(), y.ravel()])
    return np.linalg.lstsq(a, z.ravel(), rcond=None)[0]


def plane_slope_deg(part: Part, box: Box, axis: str) -> float:
    """atan of the least-squares plane's slope along ``axis`` over a rectangle, deg."""
    c = plane(part, box)
    return math.degrees(math.atan(c[1] if axis == "x" else c[2]))


def step_height(part: Part, ref: Box, target: Box) -> float:
    """The step tool's definition on the true surface: the mean over the target of z
    minus the reference region's plane (vertical), mm. Over a sloped reference that
    plane is extrapolated, so the step differs from the two regions' mean heights."""
    c = plane(part, ref)
    x, y, z = _grid(part, target)
    return float(np.nanmean(z - (c[0] + c[1] * x + c[2] * y)))


def crossing_width(part: Part, *, level: float, at: float, span: tuple[float, float],
                   along: bool) -> float:
    """From the first to the last crossing of ``level`` by the true profile, mm."""
    s = np.arange(span[0], span[1], 0.002)
    z = part.height(np.full_like(s, at), s) if along else part.height(s, np.full_like(s, at))
    d = z - level
    i = np.flatnonzero(np.sign(d[:-1]) != np.sign(d[1:]))
    cross = s[i] + (s[i + 1] - s[i]) * d[i] / (d[i] - d[i + 1])
    return float(cross[-1] - cross[0])


def level_circle(part: Part, centre: tuple[float, float], *, level: float,
                 radii: tuple[float, float], box: Box) -> tuple[float, float, float]:
    """The least-squares circle (algebraic, Kasa) through the outermost crossings of
    ``level`` by the true surface along 720 rays from ``centre`` (those inside ``box``,
    as the tool sees them): its diameter and centre x, y, mm."""
    s = np.arange(radii[0], radii[1], 0.002)
    xs, ys = [], []
    for a in np.linspace(0.0, 2 * math.pi, 720, endpoint=False):
        x, y = centre[0] + s * math.cos(a), centre[1] + s * math.sin(a)
        d = part.height(x, y) - level
        i = np.flatnonzero(np.sign(d[:-1]) != np.sign(d[1:]))
        if i.size:
            k = i[-1]
            t = d[k] / (d[k] - d[k + 1])
            px, py = x[k] + t * (x[k + 1] - x[k]), y[k] + t * (y[k + 1] - y[k])
            if box[0][0] <= px <= box[0][1] and box[1][0] <= py <= box[1][1]:
                xs.append(px)
                ys.append(py)
    px, py = np.asarray(xs), np.asarray(ys)
    c = np.linalg.lstsq(np.column_stack([px, py, np.ones_like(px)]), px**2 + py**2,
                        rcond=None)[0]
    cx, cy = c[0] / 2, c[1] / 2
    return 2 * math.sqrt(c[2] + cx**2 + cy**2), float(cx), float(cy)


def volume_mm3(part: Part, box: Box, plane_z: float) -> float:
    """The volume between the true surface and z = plane_z over a rectangle, mm3."""
    (x0, x1), (y0, y1) = box
    return float(np.nanmean(_grid(part, box)[2] - plane_z) * (x1 - x0) * (y1 - y0))


def region(box: Box) -> dict[str, list[float]]:
    return {"x_mm": list(box[0]), "y_mm": list(box[1])}


def tol(value: str, bound: float) -> dict[str, Any]:
    return {value: [-bound, bound]}


def height_tool(part: Part, name: str, box: Box) -> dict[str, Any]:
    return {"name": name, "type": "height", "region": region(box),
            "nominal": {"height_mm": round(mean_height(part, box), 4)},
            "tolerance": tol("height_mm", 0.01)}


def step_tool(part: Part, name: str, ref: Box, target: Box) -> dict[str, Any]:
    step = step_height(part, ref, target)
    return {"name": name, "type": "step", "regions": [region(ref), region(target)],
            "nominal": {"step_mm": round(step, 4)}, "tolerance": tol("step_mm", 0.01)}


def flatness_tool(name: str, box: Box) -> dict[str, Any]:
    return {"name": name, "type": "flatness", "region": region(box),
            "nominal": {"rms_mm": 0.0}, "tolerance": {"rms_mm": [0.0, 0.03]}}


def angle_tool(part: Part, name: str, box: Box, axis: str) -> dict[str, Any]:
    return {"name": name, "type": "angle", "axis": axis, "region": region(box),
            "nominal": {"angle_deg": round(plane_slope_deg(part, box, axis), 3)},
            "tolerance": tol("angle_deg", 0.1)}


def width_tool(part: Part, name: str, *, level: float, at: float, span: tuple[float, float],
               along: bool) -> dict[str, Any]:
    section = ({"x_mm": at, "y_mm": list(span)} if along else {"y_mm": at, "x_mm": list(span)})
    width = crossing_width(part, level=level, at=at, span=span, along=along)
    return {"name": name, "type": "width", "section": section, "level_mm": level,
            "nominal": {"width_mm": round(width, 4)}, "tolerance": tol("width_mm", 0.05)}


def volume_tool(part: Part, name: str, box: Box, plane_z: float) -> dict[str, Any]:
    """A volume on 1 mm cells: profiles 0.5 mm apart fill too few of the default
    0.2 mm cells (measure/volume.py refuses under half)."""
    (x0, x1), (y0, y1) = box
    area = (x1 - x0) * (y1 - y0)
    return {"name": name, "type": "volume", "region": region(box), "plane_z_mm": plane_z,
            "cell_mm": 1.0, "nominal": {"volume_mm3": round(volume_mm3(part, box, plane_z), 2)},
            "tolerance": tol("volume_mm3", round(0.01 * area, 2))}


def mickey_mouse(part: Part) -> list[dict[str, Any]]:
    """A head (sphere R 30 about (0, 31, -10)) and two ears (R 16 about (+-27, 58, -4))
    on a 2 mm base (sample_parts/make_assets.py)."""
    base = ((-42.0, -34.0), (4.0, 14.0))
    apex = ((-1.5, 1.5), (29.5, 32.5))
    level = 10.0
    outline = ((-26.0, 26.0), (6.0, 50.0))
    # the sphere's circle at z = 10 is 2 sqrt(30^2 - 20^2) = 44.721 mm; the mesh the
    # simulator renders (a subdivided icosahedron, rasterised) gives 15 um less
    diameter, cx, cy = level_circle(part, (0.0, 31.0), level=level, radii=(15.0, 28.0),
                                    box=outline)
    return [
        height_tool(part, "base", base),
        flatness_tool("base_flatness", base),
        height_tool(part, "head_top", apex),
        step_tool(part, "head_step", base, apex),
        height_tool(part, "ear_top", ((-28.5, -25.5), (56.5, 59.5))),
        {"name": "head_outline", "type": "circle", "level_mm": level,
         "region": region(outline),
         "nominal": {"diameter_mm": round(diameter, 4), "x_mm": round(cx, 4),
                     "y_mm": round(cy, 4)},
         "tolerance": {"diameter_mm": [-0.05, 0.05], "x_mm": [-0.05, 0.05],
                       "y_mm": [-0.05, 0.05]}},
    ]


def aluminum_stamped(part: Part) -> list[dict[str, Any]]:
    """A pan 10 mm above a 2 mm flange with a bead across it and a ramp at the far end
    (the ``stamped`` recipe)."""
    pan = ((-20.0, 20.0), (14.5, 18.5))
    flange = ((41.0, 44.0), (20.0, 50.0))
    return [
        height_tool(part, "pan", pan),
        flatness_tool("pan_flatness", pan),
        height_tool(part, "flange", flange),
        step_tool(part, "pan_step", flange, pan),
        height_tool(part, "bead_top", ((-10.0, 10.0), (35.5, 36.5))),
        width_tool(part, "pan_width", level=7.0, at=16.5, span=(-44.0, 44.0), along=False),
        angle_tool(part, "ramp", ((-10.0, 10.0), (61.0, 63.0)), "y"),
    ]


def brown_convex(part: Part) -> list[dict[str, Any]]:
    """A barrel z = 2 + 18 sqrt(1 - (x/140)^2 - ((y-36)/34)^2) (the ``dome`` recipe). It
    has no flat area in the scan range, so its step is the crown against the near
    flank's plane, extrapolated to the crown (negative: the crown lies below it)."""
    return [
        height_tool(part, "crown", ((-2.0, 2.0), (35.0, 37.0))),
        step_tool(part, "crown_from_flank_plane", ((-2.0, 2.0), (14.0, 16.0)), ((-2.0, 2.0), (35.0, 37.0))),
        width_tool(part, "width_at_15", level=15.0, at=0.0, span=(5.0, 65.0), along=True),
        angle_tool(part, "near_flank", ((-5.0, 5.0), (14.0, 16.0)), "y"),
        angle_tool(part, "side_slope", ((30.0, 40.0), (34.0, 38.0)), "x"),
        volume_tool(part, "crown_volume", ((-10.0, 10.0), (26.0, 46.0)), 2.0),
    ]


def pink_concave(part: Part) -> list[dict[str, Any]]:
    """A 20 mm block with a bowl 14 mm deep about y = 35 (the ``dish`` recipe)."""
    rim = ((-30.0, 30.0), (65.5, 66.8))
    bottom = ((-2.0, 2.0), (34.0, 36.0))
    return [
        height_tool(part, "bottom", bottom),
        height_tool(part, "rim", rim),
        step_tool(part, "bowl_depth", rim, bottom),
        width_tool(part, "width_at_13", level=13.0, at=0.0, span=(4.0, 66.0), along=True),
        angle_tool(part, "near_wall", ((-5.0, 5.0), (19.0, 21.0)), "y"),
        volume_tool(part, "bowl_volume", ((-10.0, 10.0), (15.0, 55.0)), 20.0),
    ]


PARTS: dict[str, Callable[[Part], list[dict[str, Any]]]] = {
    "mickey_mouse": mickey_mouse, "aluminum_stamped": aluminum_stamped,
    "brown_convex": brown_convex, "pink_concave": pink_concave,
}


def job(name: str, *, step_mm: float = 0.5) -> dict[str, Any]:
    """The job of one part, its nominals from its geometry."""
    part = load_part(name)
    start, stop = part.scan_range_mm
    scan = {**SCANS[name], "start_mm": start, "stop_mm": stop, "step_mm": step_mm}
    return {"name": f"{name}_inspection", "part": name, "scan": scan, "tools": PARTS[name](part)}


def main(out: Path) -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for name in PARTS:
        path = out / f"{name}.json"
        path.write_text(json.dumps(job(name), indent=1) + "\n")
        paths.append(path)
    return paths


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=HERE / "jobs", help="where the jobs go")
    for p in main(ap.parse_args().out):
        print(p)
