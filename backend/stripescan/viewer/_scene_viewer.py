"""The workstation's 3D view: one viser server holding every run's cloud and surface.

Scene tree (scene unit: metre; part coordinates are mm and scaled by 1e-3)::

    /stage                      a 10 mm grid on the stage top under the shown runs
    /runs/<run>                 frame of one run (moved along x in side-by-side layout)
    /runs/<run>/reference       the part's true surface, faint (a checkbox toggles it)
    /runs/<run>/cloud/<k>       the k-th chunk of the run's points
    /runs/<run>/surface         the run's Delaunay surface, once set
    /runs/<run>/surface_live/<k> the k-th strip of the surface growing during the run
    /runs/<run>/label           the run's label (side-by-side layout)

Points arrive from the scan thread through :meth:`SceneViewer.add_points`, which
only queues them. A flusher thread sends each run's new points at most
``1 / min_update_interval_s`` times a second. Points are kept in chunks of
:data:`CHUNK_POINTS`; an update re-sends only the chunks that changed (the open
one, in the usual case), because colour scales are fixed per run (the part's
height range, the ASW band), so a sent point never changes colour while the
cloud grows.

The surface grows with the cloud: every :data:`LIVE_PATCH_PROFILES` profiles (one
:meth:`SceneViewer.add_points` call is one profile) the flusher triangulates the
new profiles together with the last profile of the previous strip, so strips join,
and adds the strip to the scene; the triangulation runs outside the lock, so the
scan never waits for it. The strips are thinned to an even grid, along the line and
across profiles, coarse enough that a whole part's strips hold at most
``max_surface_faces`` faces and never finer than the profile step; a triangle is
kept when its edges are at most three grid steps long, as in the run's mesh.ply.
:meth:`SceneViewer.set_surface` (the run's final surface, from all its points)
replaces the strips.
"""

from __future__ import annotations

import html
import logging
import re
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, get_args

import numpy as np
import numpy.typing as npt
import viser

from stripescan.geometry import delaunay_surface
from stripescan.parts import load_part
from stripescan.viewer._colors import height_colors, run_color, width_colors
from stripescan.viewer._guard import guard_viser
from stripescan.viewer._reference import cluster_mesh, grid_mesh

log = logging.getLogger(__name__)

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

_LAYOUT_LABELS: dict[str, Layout] = {"Overlay": "overlay", "Side by side": "side_by_side"}
_COLOR_LABELS: dict[str, ColorBy] = {
    "Height": "height",
    "Stripe width (ASW)": "asw",
    "Run": "run",
}
_NODE_NAME_RE = re.compile(r"[^A-Za-z0-9_.-]")
_SURFACE_RGB = (196, 204, 214)
_REFERENCE_RGB = (150, 150, 150)


@dataclass
class _Run:
    """One run's data and its scene nodes (guarded by the viewer's lock)."""

    run_id: str
    label: str
    part_name: str
    node: str
    color_index: int
    size_mm: tuple[float, float]
    z_range_mm: tuple[float, float]
    frame: Any
    label_node: Any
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
    live_new: int = 0
    live_busy: bool = False
    live_last_s: float = float("-inf")
    live_patches: list[tuple[Any, npt.NDArray[np.float32], npt.NDArray[np.uint32]]] = field(
        default_factory=list)
    checkbox: Any = None
    ended: bool = False


class SceneViewer:
    """The 3D view of the workstation, served by viser's own web client.

    Args:
        host: address to listen on.
        port: port to listen on; 0 picks a free one.
        min_update_interval_s: least time between two cloud updates of one run, s.
        max_runs: runs kept in the scene; beyond it the oldest ended run that is
            not shown is dropped (:meth:`has_run` says whether one is still there).
        point_size_mm: initial point size, mm.
        max_points_shown: most points drawn per run; beyond it every k-th point is
            drawn (the view's panel changes it). Keeps the view fluid on machines
            that render WebGL in software; the run's files keep every point.
        max_surface_faces: a larger surface is thinned by vertex clustering for display.
        verbose: let viser print its connection log.
    """

    def __init__(
        self,
        host: str = "127.0.0.1",
        port: int = 8080,
        *,
        min_update_interval_s: float = 0.2,
        max_runs: int = 16,
        point_size_mm: float = 0.4,
        max_points_shown: int = 200_000,
        max_surface_faces: int = 100_000,
        verbose: bool = False,
    ) -> None:
        if not 0 <= port <= 65535:
            raise ValueError(f"port: must be within 0..65535, got {port}")
        if min_update_interval_s < 0:
            raise ValueError(f"min_update_interval_s: must be >= 0, got {min_update_interval_s}")
        if max_runs < 1:
            raise ValueError(f"max_runs: must be >= 1, got {max_runs}")
        if max_points_shown < 1 or max_surface_faces < 1:
            raise ValueError("max_points_shown and max_surface_faces: must be >= 1")
        self.host = host
        self._requested_port = port
        self._min_interval_s = min_update_interval_s
        self._max_runs = max_runs
        self._point_size_mm = point_size_mm
        self._max_points_shown = max_points_shown
        self._max_surface_faces = max_surface_faces
        self._verbose = verbose
        self._lock = threading.RLock()
        self._server: viser.ViserServer | None = None
        self._runs: dict[str, _Run] = {}
        self._shown: list[str] = []
        self._layout: Layout = "overlay"
        self._color_by: ColorBy = "height"
        self._show_points = True
        self._show_surface = True
        self._show_reference = True
        self._references: dict[str, tuple[npt.NDArray[np.float32], npt.NDArray[np.uint32]]] = {}
        self._next_color = 0
        self._stop_event = threading.Event()
        self._flusher: threading.Thread | None = None
        self._legend: Any = None
        self._stage: Any = None
        self._runs_folder: Any = None
        self._layout_dropdown: Any = None
        self._syncing_gui = False

    # ------------------------------------------------------------------ lifecycle

    @property
    def port(self) -> int:
        """The port the viewer listens on (the requested one until started)."""
        if self._server is not None:
            return self._server.get_port()
        return self._requested_port

    @property
    def running(self) -> bool:
        """Whether the viser server is up."""
        return self._server is not None

    def start(self) -> None:
        """Start the viser server and the update thread.

        Raises:
            RuntimeError: already started, or the requested port is taken (viser
                would silently have moved to another one).
        """
        with self._lock:
            if self._server is not None:
                raise RuntimeError(f"the 3D viewer is already running on port {self.port}")
            server = viser.ViserServer(host=self.host, port=self._requested_port,
                                       verbose=self._verbose)
            bound = server.get_port()
            if self._requested_port != 0 and bound != self._requested_port:
                server.stop()
                raise RuntimeError(
                    f"3D viewer: port {self._requested_port} on {self.host} is in use "
                    f"(viser would have moved to {bound}); free it or choose another viser port"
                )
            self._server = server
            self.proxy_headers = guard_viser(server)  # only the workstation's proxy is served
            self._setup_scene(server)
            self._setup_gui(server)
            self._stop_event.clear()
            self._flusher = threading.Thread(
                target=self._flush_loop, name="stripescan-viewer-flush", daemon=True
            )
            self._flusher.start()

    def stop(self) -> None:
        """Stop the server and free its port (idempotent)."""
        self._stop_event.set()
        flusher, self._flusher = self._flusher, None
        if flusher is not None:
            flusher.join(timeout=5.0)
        with self._lock:
            server, self._server = self._server, None
            self._runs.clear()
            self._shown = []
            self._legend = None
            self._stage = None
            self._runs_folder = None
            self._layout_dropdown = None
        if server is not None:
            server.stop()

    def __enter__(self) -> SceneViewer:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # ------------------------------------------------------------------ runs

    def begin_run(self, run_id: str, label: str, part_name: str) -> None:
        """Add a run: an empty cloud and the part's true surface as reference.

        The new run is shown alone (overlay layout) and the camera frames it.
        A run already in the scene under the same id is replaced.

        Raises:
            stripescan.parts.PartError: unknown part.
        """
        part = load_part(part_name)
        server = self._need_server()
        with self._lock:
            if run_id in self._runs:
                self._drop_run(run_id)
            self._evict()
            node = f"/runs/{_node_name(run_id)}"
            z_lo = 0.0
            z_hi = max(float(part.z_max_mm), z_lo + 1.0)
            run = _Run(
                run_id=run_id,
                label=label or run_id,
                part_name=part_name,
                node=node,
                color_index=self._next_color,
                size_mm=(float(part.size_mm[0]), float(part.size_mm[1])),
                z_range_mm=(z_lo, z_hi),
                frame=server.scene.add_frame(node, show_axes=False, visible=False),
                label_node=server.scene.add_label(
                    f"{node}/label", label or run_id,
                    position=(0.0, -4.0 * MM, z_hi * MM), anchor="top-center",
                    visible=False,
                ),
            )
            run.live_grid_mm = live_grid_mm(run.size_mm, self._max_surface_faces)
            self._next_color += 1
            vertices_m, faces = self._reference_mesh(part_name)
            run.reference = server.scene.add_mesh_simple(
                f"{node}/reference", vertices_m, faces, color=_REFERENCE_RGB, opacity=0.25,
                side="double", cast_shadow=False, receive_shadow=False,
                visible=self._show_reference,
            )
            with self._runs_folder:
                run.checkbox = server.gui.add_checkbox(
                    f"{run.label} ({run_id[:8]})", False,
                    hint=f"run {run_id}, part {part_name}",
                )
            run.checkbox.on_update(lambda _: self._on_run_toggled())
            self._runs[run_id] = run
            self._show(server, [run_id], "overlay")

    def add_points(
        self, run_id: str, points: npt.ArrayLike, asw_px: npt.ArrayLike
    ) -> None:
        """Append points to a run's cloud (thread-safe, cheap: the update thread sends them).

        Args:
            run_id: a run added by :meth:`begin_run`.
            points: (N, 3) float64 part-frame points, mm.
            asw_px: (N,) stripe width of each point's frame, px (NaN: unknown).

        Raises:
            KeyError: unknown run.
            ValueError: wrong shapes.
        """
        pts = np.asarray(points, dtype=np.float64)
        asw = np.asarray(asw_px, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise ValueError(f"points: must have shape (N, 3), got {pts.shape}")
        if asw.shape != (pts.shape[0],):
            raise ValueError(f"asw_px: must have shape ({pts.shape[0]},), got {asw.shape}")
        keep = np.isfinite(pts).all(axis=1)
        if not keep.all():
            pts, asw = pts[keep], asw[keep]
        if len(pts) == 0:
            with self._lock:
                self._need_run(run_id)
            return
        pts_m = (pts * MM).astype(np.float32)
        profile = pts.copy()
        with self._lock:
            run = self._need_run(run_id)
            run.pending_m.append(pts_m)
            run.pending_asw.append(asw.copy())
            run.n_points += len(pts_m)
            if run.surface_m is None:
                run.live_profiles.append(profile)
                run.live_new += 1

    def set_surface(
        self, run_id: str, vertices: npt.ArrayLike, faces: npt.ArrayLike
    ) -> None:
        """Show a run's surface mesh (its Delaunay triangulation).

        Args:
            run_id: a run added by :meth:`begin_run`.
            vertices: (V, 3) float64 part-frame vertices, mm.
            faces: (F, 3) int vertex indices.

        A surface of more than ``max_surface_faces`` faces is drawn thinned by vertex
        clustering (cells from :data:`SURFACE_CELL_MM` up, until it fits).

        Raises:
            KeyError: unknown run.
            ValueError: wrong shapes or indices out of range.
        """
        v = np.asarray(vertices, dtype=np.float64)
        f = np.asarray(faces)
        if v.ndim != 2 or v.shape[1] != 3:
            raise ValueError(f"vertices: must have shape (V, 3), got {v.shape}")
        if f.ndim != 2 or f.shape[1] != 3 or (f.size and not np.issubdtype(f.dtype, np.integer)):
            raise ValueError(f"faces: must be integer indices of shape (F, 3), got {f.shape}")
        if f.size and (f.min() < 0 or f.max() >= len(v)):
            raise ValueError(f"faces: indices must be within 0..{len(v) - 1}")
        server = self._need_server()
        faces_in = len(f)
        cell_mm = SURFACE_CELL_MM
        while len(f) > self._max_surface_faces:
            v, f = cluster_mesh(v, f, cell_mm=cell_mm)
            cell_mm *= 1.6
        with self._lock:
            run = self._need_run(run_id)
            run.surface_m = ((v * MM).astype(np.float32), f.astype(np.uint32))
            run.surface_faces_in = faces_in
            for node, _, _ in run.live_patches:
                node.remove()
            run.live_patches, run.live_profiles, run.live_new = [], [], 0
            self._send_surface(server, run)

    def end_run(self, run_id: str) -> None:
        """Mark a run complete and send whatever points are still queued.

        Raises:
            KeyError: unknown run.
        """
        server = self._need_server()
        with self._lock:
            run = self._need_run(run_id)
            run.ended = True
            self._flush(server, run)

    def remove_run(self, run_id: str) -> None:
        """Take a run out of the scene (e.g. when it is deleted); unknown ids are ignored."""
        with self._lock:
            if run_id in self._runs:
                self._drop_run(run_id)
                self._shown = [r for r in self._shown if r != run_id]

    def has_run(self, run_id: str) -> bool:
        """Whether a run is in the scene (runs beyond ``max_runs`` get dropped)."""
        with self._lock:
            return run_id in self._runs

    def point_count(self, run_id: str) -> int:
        """Points received for a run so far.

        Raises:
            KeyError: unknown run.
        """
        with self._lock:
            return self._need_run(run_id).n_points

    def show_runs(self, run_ids: Sequence[str], layout: Layout = "overlay") -> list[str]:
        """Show these runs only, overlaid or side by side, and frame them.

        Side by side puts each run's nodes next to the previous one along x, the
        part width plus :data:`SIDE_BY_SIDE_GAP_MM` apart, in the given order.

        Args:
            run_ids: runs to show, in order.
            layout: "overlay" or "side_by_side".

        Returns:
            The ids that are not in the scene (never added, removed or dropped);
            the caller may add them again (begin_run, add_points, set_surface,
            end_run) and call this once more.

        Raises:
            ValueError: unknown layout.
        """
        if layout not in get_args(Layout):
            raise ValueError(f"layout: must be overlay or side_by_side, got {layout!r}")
        server = self._need_server()
        with self._lock:
            missing = [r for r in run_ids if r not in self._runs]
            shown = [r for r in dict.fromkeys(run_ids) if r in self._runs]
            self._show(server, shown, layout)
            return missing

    def stats(self) -> dict[str, Any]:
        """What the view holds: port, connected clients, shown runs, and per run its
        points (received and drawn), chunks, updates sent, whether it ended, its
        surface's faces (given and drawn), and its x offset (mm) in the layout."""
        with self._lock:
            server = self._server
            return {
                "port": self.port,
                "running": server is not None,
                "clients": len(server.get_clients()) if server is not None else 0,
                "layout": self._layout,
                "color_by": self._color_by,
                "shown": list(self._shown),
                "runs": {
                    r.run_id: {
                        "points": r.n_points,
                        "points_shown": sum(len(c[:: r.stride]) for c in r.chunks_m),
                        "chunks": len(r.chunks_m),
                        "updates": r.updates,
                        "ended": r.ended,
                        "surface": r.surface_m is not None,
                        "surface_faces": 0 if r.surface_m is None else len(r.surface_m[1]),
                        "surface_faces_in": r.surface_faces_in,
                        "surface_live_patches": len(r.live_patches),
                        "surface_live_faces": sum(len(p[2]) for p in r.live_patches),
                        "offset_mm": float(r.frame.position[0]) / MM,
                    }
                    for r in self._runs.values()
                },
            }

    def surface_shown(
        self, run_id: str
    ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int64]]:
        """The surface the view draws for a run, vertices in mm and faces: the final
        one once set (thinned for display), else the strips grown so far (possibly none).

        Raises:
            KeyError: unknown run.
        """
        with self._lock:
            run = self._need_run(run_id)
            if run.surface_m is not None:
                pieces = [(run.surface_m[0], run.surface_m[1])]
            else:
                pieces = [(v, f) for _, v, f in run.live_patches]
        vertices, faces, base = [], [], 0
        for v, f in pieces:
            vertices.append(v.astype(np.float64) / MM)
            faces.append(f.astype(np.int64) + base)
            base += len(v)
        if not vertices:
            return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64)
        return np.concatenate(vertices), np.concatenate(faces)

    # ------------------------------------------------------------------ internals

    def _need_server(self) -> viser.ViserServer:
        server = self._server
        if server is None:
            raise RuntimeError("the 3D viewer is not running: call start() first")
        return server

    def _need_run(self, run_id: str) -> _Run:
        try:
            return self._runs[run_id]
        except KeyError:
            raise KeyError(f"run {run_id!r} is not in the 3D view: call begin_run first") from None

    def _reference_mesh(
        self, part_name: str
    ) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.uint32]]:
        cached = self._references.get(part_name)
        if cached is None:
            part = load_part(part_name)
            vertices, faces = grid_mesh(part.height, part.size_mm, cell_mm=REFERENCE_CELL_MM)
            cached = ((vertices * MM).astype(np.float32), faces.astype(np.uint32))
            self._references[part_name] = cached
        return cached

    def _setup_scene(self, server: viser.ViserServer) -> None:
        server.scene.set_up_direction("+z")
        # No shadows: nothing here needs them, and each costs a render pass.
        server.scene.configure_default_lights(enabled=True, cast_shadow=False)
        server.initial_camera.near = 0.001
        server.initial_camera.far = 50.0
        server.initial_camera.fov = float(np.deg2rad(45.0))
        self._frame_camera(server, (-0.05, 0.05), (0.0, 0.07), (0.0, 0.02))

    def _setup_gui(self, server: viser.ViserServer) -> None:
        server.gui.configure_theme(dark_mode=True, show_logo=False, show_share_button=False,
                                   control_width="small")
        server.gui.set_panel_label("stripescan 3D view")
        color_by = server.gui.add_dropdown(
            "Colour by", tuple(_COLOR_LABELS), initial_value="Height",
            hint="Colour the points by height, by the stripe width of their frame, or by run",
        )
        show_points = server.gui.add_checkbox("Points", True)
        show_surface = server.gui.add_checkbox("Surface mesh", True)
        show_reference = server.gui.add_checkbox(
            "Reference (true part)", True, hint="The part's true surface, faint",
        )
        point_size = server.gui.add_slider(
            "Point size (mm)", min=0.1, max=2.0, step=0.1, initial_value=self._point_size_mm,
        )
        max_shown = server.gui.add_slider(
            "Max points (k)", min=50, max=2000, step=50,
            initial_value=int(min(max(round(self._max_points_shown / 50_000) * 50, 50), 2000)),
            hint="Most points drawn per run; beyond it every k-th point is drawn",
        )
        self._legend = server.gui.add_html(self._legend_html())

        @max_shown.on_update
        def _(_: Any) -> None:
            with self._lock:
                self._max_points_shown = int(max_shown.value) * 1000
                if self._server is not None:
                    for run in self._runs.values():
                        self._flush(self._server, run)
        self._layout_dropdown = server.gui.add_dropdown(
            "Layout", tuple(_LAYOUT_LABELS), initial_value="Overlay",
            hint="Overlay the shown runs, or place them side by side along x",
        )
        self._runs_folder = server.gui.add_folder("Runs shown")
        layout = self._layout_dropdown
        # Start as a bar: the view is small inside the operator UI; a click opens the panel.
        server.gui.main_panel.minimize()

        @layout.on_update
        def _(_: Any) -> None:
            with self._lock:
                if self._syncing_gui or self._server is None:
                    return
                self._show(self._server, list(self._shown), _LAYOUT_LABELS[layout.value])

        @color_by.on_update
        def _(_: Any) -> None:
            with self._lock:
                self._color_by = _COLOR_LABELS[color_by.value]
                self._recolor_all()

        @show_points.on_update
        def _(_: Any) -> None:
            with self._lock:
                self._show_points = show_points.value
                for run in self._runs.values():
                    for node in run.cloud_nodes:
                        node.visible = self._show_points

        @show_surface.on_update
        def _(_: Any) -> None:
            with self._lock:
                self._show_surface = show_surface.value
                for run in self._runs.values():
                    if run.surface is not None:
                        run.surface.visible = self._show_surface
                    for node, _, _ in run.live_patches:
                        node.visible = self._show_surface

        @show_reference.on_update
        def _(_: Any) -> None:
            with self._lock:
                self._show_reference = show_reference.value
                for run in self._runs.values():
                    if run.reference is not None:
                        run.reference.visible = self._show_reference

        @point_size.on_update
        def _(_: Any) -> None:
            with self._lock:
                self._point_size_mm = float(point_size.value)
                for run in self._runs.values():
                    for node in run.cloud_nodes:
                        node.point_size = self._point_size_mm * MM

    def _on_run_toggled(self) -> None:
        """A run's checkbox in the viewer's own panel changed: show the checked runs."""
        with self._lock:
            if self._syncing_gui or self._server is None:
                return
            shown = [r.run_id for r in self._runs.values() if r.checkbox.value]
            self._show(self._server, shown, self._layout)

    def _sync_gui(self) -> None:
        """Make the run checkboxes and the layout dropdown match what is shown."""
        self._syncing_gui = True
        try:
            for run in self._runs.values():
                want = run.run_id in self._shown
                if run.checkbox is not None and run.checkbox.value != want:
                    run.checkbox.value = want
            if self._layout_dropdown is not None:
                label = next(k for k, v in _LAYOUT_LABELS.items() if v == self._layout)
                if self._layout_dropdown.value != label:
                    self._layout_dropdown.value = label
        finally:
            self._syncing_gui = False

    def _legend_html(self) -> str:
        def swatch(rgb: tuple[int, int, int]) -> str:
            return (f'<span style="display:inline-block;width:10px;height:10px;'
                    f'margin-right:4px;background:rgb{rgb}"></span>')

        style = 'style="font-size:12px;line-height:1.5;padding:2px 0"'
        if self._color_by == "height":
            runs = [self._runs[r] for r in self._shown if r in self._runs]
            lo, hi = runs[0].z_range_mm if runs else (0.0, 1.0)
            return (f'<div {style}>Height {lo:.1f} mm '
                    f'<span style="display:inline-block;width:90px;height:10px;vertical-align:middle;'
                    f'background:linear-gradient(90deg,#440154,#3b518b,#21908d,#5cc863,#fde725)">'
                    f'</span> {hi:.1f} mm</div>')
        if self._color_by == "asw":
            return (f'<div {style}>{swatch((40, 70, 200))}narrow &lt; 8 px<br>'
                    f'{swatch((60, 200, 90))}in band 8-12 px<br>'
                    f'{swatch((220, 40, 40))}wide &gt; 12 px<br>'
                    f'{swatch((128, 128, 128))}unknown</div>')
        rows = [f"{swatch(run_color(self._runs[r].color_index))}{html.escape(self._runs[r].label)}"
                for r in self._shown if r in self._runs]
        return f'<div {style}>{"<br>".join(rows) or "no run shown"}</div>'

    def _update_legend(self) -> None:
        if self._legend is not None:
            self._legend.content = self._legend_html()

    def _colors(self, run: _Run, k: int) -> npt.NDArray[np.uint8]:
        """Colours of the drawn points (every ``run.stride``-th) of chunk k."""
        pts = run.chunks_m[k][:: run.stride]
        if self._color_by == "height":
            return height_colors(pts[:, 2] / MM, z_range_mm=run.z_range_mm)
        if self._color_by == "asw":
            return width_colors(run.chunks_asw[k][:: run.stride])
        rgb = np.array(run_color(run.color_index), dtype=np.uint8)
        return np.broadcast_to(rgb, (len(pts), 3)).copy()

    def _flush_loop(self) -> None:
        tick = max(min(self._min_interval_s / 4.0, 0.05), 0.01)
        while not self._stop_event.wait(tick):
            jobs: list[tuple[_Run, list[npt.NDArray[np.float64]]]] = []
            with self._lock:
                server = self._server
                if server is None:
                    continue
                now = time.monotonic()
                for run in list(self._runs.values()):
                    if run.pending_m and now - run.last_sent_s >= self._min_interval_s:
                        self._flush(server, run)
                    profiles = self._take_live_job(run, now)
                    if profiles is not None:
                        jobs.append((run, profiles))
            for run, profiles in jobs:
                self._grow_surface(run, profiles)

    def _flush(self, server: viser.ViserServer, run: _Run) -> None:
        """Move queued points into chunks and send the chunks that changed."""
        if run.pending_m:
            pieces_m, pieces_asw = run.pending_m, run.pending_asw
            if run.chunks_m and len(run.chunks_m[-1]) < CHUNK_POINTS:
                # Reopen the last chunk: it is re-sent with the new points.
                pieces_m = [run.chunks_m.pop(), *pieces_m]
                pieces_asw = [run.chunks_asw.pop(), *pieces_asw]
            start = len(run.chunks_m)
            merged_m = np.concatenate(pieces_m)
            merged_asw = np.concatenate(pieces_asw)
            for i in range(0, len(merged_m), CHUNK_POINTS):
                run.chunks_m.append(merged_m[i:i + CHUNK_POINTS])
                run.chunks_asw.append(merged_asw[i:i + CHUNK_POINTS])
            run.pending_m, run.pending_asw = [], []
            run.dirty_from = start if run.dirty_from is None else min(run.dirty_from, start)
        stride = max(1, -(-run.n_points // self._max_points_shown))
        if stride != run.stride:
            run.stride = stride
            run.dirty_from = 0
        if run.dirty_from is None:
            return
        for k in range(run.dirty_from, len(run.chunks_m)):
            handle = server.scene.add_point_cloud(
                f"{run.node}/cloud/{k}", run.chunks_m[k][:: run.stride], self._colors(run, k),
                point_size=self._point_size_mm * MM, point_shape="rounded",
                precision="float32", point_shading="flat", visible=self._show_points,
            )
            if k < len(run.cloud_nodes):
                run.cloud_nodes[k] = handle
            else:
                run.cloud_nodes.append(handle)
        run.dirty_from = None
        run.updates += 1
        run.last_sent_s = time.monotonic()

    def _recolor_all(self) -> None:
        server = self._server
        if server is None:
            return
        for run in self._runs.values():
            if run.chunks_m:
                run.dirty_from = 0
                self._flush(server, run)
            if run.surface_m is not None:
                self._send_surface(server, run)
            run.live_patches = [(self._send_live_patch(server, run, k, v, f), v, f)
                                for k, (_, v, f) in enumerate(run.live_patches)]
        self._update_legend()

    def _surface_color(self, run: _Run) -> tuple[int, int, int]:
        return run_color(run.color_index) if self._color_by == "run" else _SURFACE_RGB

    def _add_surface_mesh(self, server: viser.ViserServer, run: _Run, name: str,
                          vertices_m: npt.NDArray[np.float32],
                          faces: npt.NDArray[np.uint32]) -> Any:
        return server.scene.add_mesh_simple(
            f"{run.node}/{name}", vertices_m, faces, color=self._surface_color(run),
            side="double", cast_shadow=False, receive_shadow=False, visible=self._show_surface,
        )

    def _send_surface(self, server: viser.ViserServer, run: _Run) -> None:
        assert run.surface_m is not None
        run.surface = self._add_surface_mesh(server, run, "surface", *run.surface_m)

    def _send_live_patch(self, server: viser.ViserServer, run: _Run, k: int,
                         vertices_m: npt.NDArray[np.float32],
                         faces: npt.NDArray[np.uint32]) -> Any:
        return self._add_surface_mesh(server, run, f"surface_live/{k}", vertices_m, faces)

    def _take_live_job(self, run: _Run, now: float) -> list[npt.NDArray[np.float64]] | None:
        """The profiles of the run's next strip, if one is due (called under the lock)."""
        if run.live_busy or run.surface_m is not None or run.live_new == 0:
            return None
        if run.live_new < LIVE_PATCH_PROFILES and not run.ended:
            return None
        if now - run.live_last_s < LIVE_PATCH_INTERVAL_S or len(run.live_profiles) < 2:
            return None
        taken = run.live_profiles[: LIVE_PATCH_MAX_PROFILES + 1]
        run.live_profiles = run.live_profiles[len(taken) - 1:]
        run.live_new = len(run.live_profiles) - 1
        run.live_busy = True
        run.live_last_s = now
        return taken

    def _grow_surface(self, run: _Run, profiles: list[npt.NDArray[np.float64]]) -> None:
        """Triangulate one strip (outside the lock) and add it to the scene."""
        try:
            try:
                strip = strip_surface(profiles, run.live_grid_mm)
            except (ValueError, RuntimeError, MemoryError):
                strip = None  # a degenerate strip (e.g. one line of points) draws nothing
            with self._lock:
                server = self._server
                if (strip is None or server is None or self._runs.get(run.run_id) is not run
                        or run.surface_m is not None):
                    return
                vertices_m = (strip[0] * MM).astype(np.float32)
                faces = strip[1].astype(np.uint32)
                node = self._send_live_patch(server, run, len(run.live_patches), vertices_m,
                                             faces)
                run.live_patches.append((node, vertices_m, faces))
        except Exception:  # the flusher must live on: it also sends every run's points
            log.exception("3D viewer: a strip of the growing surface of run %s failed",
                          run.run_id)
        finally:
            with self._lock:
                run.live_busy = False

    def _drop_run(self, run_id: str) -> None:
        run = self._runs.pop(run_id)
        run.frame.remove()  # removes the run's whole subtree
        if run.checkbox is not None:
            run.checkbox.remove()

    def _evict(self) -> None:
        """Drop the oldest ended runs not shown until there is room for one more."""
        while len(self._runs) >= self._max_runs:
            victim = next((r for r in self._runs.values()
                           if r.ended and r.run_id not in self._shown), None)
            if victim is None:
                victim = next((r for r in self._runs.values() if r.run_id not in self._shown),
                              next(iter(self._runs.values())))
            self._drop_run(victim.run_id)
            self._shown = [r for r in self._shown if r != victim.run_id]

    def _show(self, server: viser.ViserServer, shown: list[str], layout: Layout) -> None:
        self._shown = shown
        self._layout = layout
        x_mm = 0.0
        x_lo_mm, x_hi_mm, y_hi_mm, z_hi_mm = 0.0, 0.0, 0.0, 0.0
        for i, run_id in enumerate(shown):
            run = self._runs[run_id]
            half = run.size_mm[0] / 2.0
            if layout == "side_by_side" and i > 0:
                x_mm += half
            run.frame.position = (x_mm * MM, 0.0, 0.0)
            x_lo_mm = min(x_lo_mm, x_mm - half)
            x_hi_mm = max(x_hi_mm, x_mm + half)
            y_hi_mm = max(y_hi_mm, run.size_mm[1])
            z_hi_mm = max(z_hi_mm, run.z_range_mm[1])
            if layout == "side_by_side":
                x_mm += half + SIDE_BY_SIDE_GAP_MM
            run.label_node.visible = layout == "side_by_side" and len(shown) > 1
        for run_id, run in self._runs.items():
            run.frame.visible = run_id in shown
        if shown:
            x_range = (x_lo_mm * MM, x_hi_mm * MM)
            y_range = (0.0, y_hi_mm * MM)
            self._stage = server.scene.add_grid(
                "/stage", width=(x_hi_mm - x_lo_mm + 20.0) * MM, height=(y_hi_mm + 20.0) * MM,
                plane="xy", cell_size=10.0 * MM, section_size=50.0 * MM,
                cell_color=(70, 70, 70), section_color=(110, 110, 110),
                position=(sum(x_range) / 2.0, y_hi_mm / 2.0 * MM, -0.05 * MM),
                shadow_opacity=0.0,
            )
            self._frame_camera(server, x_range, y_range, (0.0, z_hi_mm * MM))
        self._update_legend()
        self._sync_gui()

    def _frame_camera(
        self,
        server: viser.ViserServer,
        x_range: tuple[float, float],
        y_range: tuple[float, float],
        z_range: tuple[float, float],
    ) -> None:
        """Point the initial and every connected client's camera at a box (metres)."""
        center = np.array([sum(x_range) / 2.0, sum(y_range) / 2.0, sum(z_range) / 2.0])
        extent = max(x_range[1] - x_range[0], y_range[1] - y_range[0], 1e-3)
        # From in front of the part (low y), above it: 45 deg vertical field of view.
        distance = 1.25 * extent
        direction = np.array([0.0, -0.75, 0.66])
        position = center + distance * direction / np.linalg.norm(direction)
        server.initial_camera.look_at = tuple(center)
        server.initial_camera.position = tuple(position)
        for client in server.get_clients().values():
            try:
                client.camera.position = tuple(position)
                client.camera.look_at = tuple(center)
            except (AssertionError, ValueError):
                # The client has not reported its camera yet; the initial camera applies.
                continue


def client_index_path() -> Path:
    """viser's own web client (one self-contained HTML file), for a server that serves
    it itself and passes its websocket through (the workstation's ``/viewer/``)."""
    return Path(viser.__file__).resolve().parent / "client" / "build" / "index.html"


def live_grid_mm(size_mm: tuple[float, float], max_faces: int = 100_000) -> float:
    """The grid of the growing surface on a part of this footprint (mm): coarse enough
    that strips over the whole part hold at most ``max_faces`` (2 faces a cell)."""
    return float(np.sqrt(2.0 * size_mm[0] * size_mm[1] / max_faces))


def strip_surface(
    profiles: Sequence[npt.NDArray[np.float64]], grid_mm: float
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int64]] | None:
    """One strip of the growing surface: the profiles (mm) thinned to an even grid of at
    least ``grid_mm`` and at least the profile step, triangulated with the edge rule of
    mesh.ply (three grid steps). The first and last profiles are always kept: they are
    shared with the neighbouring strips. None: nothing to draw."""
    y = np.array([float(np.median(p[:, 1])) for p in profiles])
    gaps = np.abs(np.diff(y))
    step_y = float(np.median(gaps[gaps > 0])) if np.any(gaps > 0) else grid_mm
    along = [np.abs(np.diff(p[:, 0])) for p in profiles if len(p) > 1]
    dx = float(np.median(np.concatenate(along))) if along else grid_mm
    dx = dx if dx > 0 else grid_mm
    grid = max(grid_mm, step_y, dx)
    # Evenly spaced profiles from the first to the last, about one grid step apart.
    rows = max(1, round(abs(y[-1] - y[0]) / grid))
    keep = np.unique(np.round(np.linspace(0, len(profiles) - 1, rows + 1)).astype(int))
    # The nominal spacing (profiles kept x the step): a gap of missing profiles (invalid
    # frames) must not widen the edge limit and get bridged.
    spacing_y = float(np.max(np.diff(keep))) * step_y if len(keep) > 1 else step_y
    stride = max(1, round(grid / dx))
    points = np.concatenate([profiles[i][::stride] for i in keep])
    surface = delaunay_surface(points, step_x_mm=dx * stride, step_y_mm=max(spacing_y, step_y))
    if not len(surface.faces):
        return None
    return surface.vertices, surface.faces


def _node_name(run_id: str) -> str:
    """A run id as one scene-tree path component."""
    name = _NODE_NAME_RE.sub("_", run_id)
    return name or "_"
