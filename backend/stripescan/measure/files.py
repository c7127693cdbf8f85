"""A run's cloud off disk: ``cloud.ply`` (or ``cloud.csv``, the export) of a run folder,
with each point's scan line (its ``frame`` where the file has one)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from stripescan.geometry.ply import read_ply_points
from stripescan.measure.cloud import Cloud


def read_cloud(path: Path) -> Cloud:
    """The cloud of a run folder (its cloud.ply, else cloud.csv) or of one such file.

    Raises:
        OSError: no cloud there, or it cannot be read.
        ValueError: the file is not a point cloud.
    """
    path = Path(path)
    if path.is_dir():
        found = [path / n for n in ("cloud.ply", "cloud.csv") if (path / n).is_file()]
        if not found:
            raise OSError(f"{path}: no cloud.ply or cloud.csv in the run folder")
        path = found[0]
    if path.suffix == ".csv":
        return _read_csv(path)
    points, props = read_ply_points(path)
    frame = props.get("frame")
    ok = np.isfinite(points).all(axis=1)
    if frame is not None:
        return Cloud(points=points[ok], line=np.asarray(frame, dtype=np.int64)[ok])
    return Cloud.of(points[ok])


def _read_csv(path: Path) -> Cloud:
    with path.open(encoding="utf-8") as f:
        lines = [line for line in f if not line.startswith("#")]
    if not lines:
        raise ValueError(f"{path.name}: empty")
    header = lines[0].strip().split(",")
    if header[:3] != ["x_mm", "y_mm", "z_mm"]:
        raise ValueError(f"{path.name}: the first columns must be x_mm, y_mm, z_mm")
    table = np.loadtxt(lines[1:], delimiter=",", ndmin=2) if len(lines) > 1 \
        else np.zeros((0, len(header)))
    points = table[:, :3]
    if "frame" in header:
        return Cloud(points=points, line=table[:, header.index("frame")].astype(np.int64))
    return Cloud.of(points)
