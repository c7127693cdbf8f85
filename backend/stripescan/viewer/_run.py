"""A run's data and scene nodes in the 3D view, and the view's constants."""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from stripescan.control import DEFAULT_BAND_PX

Layout = Literal["overlay", "side_by_side"]
ColorBy = Literal["height", "asw", "run"]

CHUNK_POINTS = 65_536
"""Points per scene node; an update re-sends only the chunks that changed."""
MM = 1e-3
"""Scene units (m) per part unit (mm)."""
SIDE_BY_SIDE_GAP_MM = 20.0
"""Gap between runs in the side-by-side layout, mm."""
REFERENCE_CELL_MM = 2.0
"""Grid spacing of the reference mesh, mm."""
SURFACE_CELL_MM = 0.5
"""First cell size of the vertex clustering that thins a large surface for display, mm."""
LIVE_PATCH_PROFILES = 20
"""New profiles that make a strip of the growing surface."""
LIVE_PATCH_MAX_PROFILES = 80
"""Most profiles in one strip (a fast scan is caught up with in several)."""
LIVE_PATCH_INTERVAL_S = 0.5
"""Least time between two strips of one run, s."""

LAYOUT_LABELS: dict[str, Layout] = {"Overlay": "overlay", "Side by side": "side_by_side"}
COLOR_LABELS: dict[str, ColorBy] = {
    "Height": "height",
    "Stripe width (ASW)": "asw",
    "Run": "run",
}
NODE_NAME_RE = re.compile(r"[^A-Za-z0-9_.-]")
SURFACE_RGB = (196, 204, 214)
REFERENCE_RGB = (150, 150, 150)


Bounds = tuple[tuple[float, float], tuple[float, float], tuple[float, float]]
"""((x_lo, x_hi), (y_lo, y_hi), (z_lo, z_hi)) of a run's points, mm."""


@dataclass
class RunState:
    """One run's data and its scene nodes (guarded by the viewer's lock)."""

    run_id: str
    label: str
    part_name: str | None
    node: str
    color_index: int
    size_mm: tuple[float, float]
    z_range_mm: tuple[float, float]
    frame: Any
    label_node: Any
    offset_mm: tuple[float, float] = (0.0, 0.0)
    """Where the run's frame is moved (x, y), mm: 0 for a part; a run without one is
    centred on x and starts at y = 0, as a part lies."""
    band_px: tuple[float, float] = DEFAULT_BAND_PX
    """The run's ASW band, px: the scale of its colours and legend by width."""
    reference: Any = None
    # Chunks of points (float32 metres) and their widths (float64 px); the last one is open.
    chunks_m: list[npt.NDArray[np.float32]] = field(default_factory=list)
    chunks_asw: list[npt.NDArray[np.float64]] = field(default_factory=list)
    pending_m: list[npt.NDArray[np.float32]] = field(default_factory=list)
    pending_asw: list[npt.NDArray[np.float64]] = field(default_factory=list)
    cloud_nodes: list[Any] = field(default_factory=list)
    dirty_from: int | None = None
    n_points: int = 0
    stride: int = 1
    updates: int = 0
    last_sent_s: float = float("-inf")
    surface_m: tuple[npt.NDArray[np.float32], npt.NDArray[np.uint32]] | None = None
    surface_faces_in: int = 0
    surface: Any = None
    # The growing surface: thinned profiles not yet triangulated (the first one is the
    # last profile of the previous strip), and the strips sent (node, vertices m, faces).
    live_profiles: list[npt.NDArray[np.float64]] = field(default_factory=list)
    live_grid_mm: float = 0.0
    rotary: bool = False  # a turn: its live strips zip angular profiles (ring_strip)
    live_new: int = 0
    live_busy: bool = False
    live_last_s: float = float("-inf")
    live_patches: list[tuple[Any, npt.NDArray[np.float32], npt.NDArray[np.uint32]]] = field(
        default_factory=list)
    checkbox: Any = None
    ended: bool = False


def node_name(run_id: str) -> str:
    """A run id as one scene-tree path component."""
    name = NODE_NAME_RE.sub("_", run_id)
    return name or "_"
