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

import contextlib
import io
import sys
import threading
from collections.abc import Sequence
from pathlib import Path
from typing import Any, get_args

import numpy as np
import numpy.typing as npt
import viser

from stripescan.control import DEFAULT_BAND_PX
from stripescan.geometry import cluster_mesh, live_grid_mm
from stripescan.parts import load_part
from stripescan.runnames import run_color_index
from stripescan.viewer._base import shown_slice
from stripescan.viewer._colors import run_color
from stripescan.viewer._guard import guard_viser
from stripescan.viewer._gui import ViewerGui
from stripescan.viewer._run import (
    MM,
    REFERENCE_RGB,
    SURFACE_CELL_MM,
    Bounds,
    Layout,
    RunState,
    node_name,
)


class SceneViewer(ViewerGui):
    """The 3D view of the workstation, served by viser's own web client.

    Args:
        host: address to listen on.
        port: port to listen on; 0 picks a free one.
        min_update_interval_s: least time between two cloud updates of one run, s.
        max_runs: runs kept in the scene; beyond it the oldest ended run that is
            not shown is dropped (:meth:`has_run` says whether one is still there).
        point_size_mm: initial point size, mm.
        max_points_shown: most points sent to the browsers per run (the point budget):
            beyond it every k-th point of the run is drawn, k = ceil(points / budget)
            (the view's panel may lower it, never raise it). Keeps the browser's page
            fluid with runs of millions of points; the run's files keep every point.
        max_surface_faces: the face budget: a larger surface is thinned by vertex
            clustering for display, and the strips of a growing one are laid on a grid
            coarse enough that a whole part's hold about this many.
        verbose: let viser print its connection log.
    """

    def start(self) -> None:
        """Start the viser server and the update thread.

        Raises:
            RuntimeError: already started, or the requested port is taken (viser
                would silently have moved to another one).
        """
        with self._lock:
            if self._server is not None:
                raise RuntimeError(f"the 3D viewer is already running on port {self.port}")
            banner = io.StringIO()
            with contextlib.redirect_stdout(banner):  # viser prints its own URLs in a box:
                server = viser.ViserServer(host=self.host, port=self._requested_port,
                                           verbose=self._verbose)  # internal, behind /viewer
            if self._verbose:
                sys.stdout.write(banner.getvalue())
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
            self._color_dropdown = None
        if server is not None:
            server.stop()

    def __enter__(self) -> SceneViewer:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def begin_run(self, run_id: str, label: str, part_name: str | None, *,
                  band_px: tuple[float, float] = DEFAULT_BAND_PX,
                  bounds_mm: Bounds | None = None, rotary: bool = False) -> None:
        """Add a run: an empty cloud and the part's true surface as reference.

        The new run is shown alone (overlay layout) and the camera frames it.
        A run already in the scene under the same id is replaced.

        Args:
            run_id: the run's id; it fixes the run's colour (colour by run), the same
                as the operator UI's (:func:`stripescan.runnames.run_color_index`).
            label: its name in the panel and the layout (the workstation gives
                :func:`stripescan.runnames.run_name`, History's name).
            part_name: the part scanned (its true surface is the reference); None for
                a run without one (an imported turn): no reference, and ``bounds_mm``
                gives its extent.
            band_px: the run's ASW band (lo, hi), px, for the colours by width.
            bounds_mm: ((x_lo, x_hi), (y_lo, y_hi), (z_lo, z_hi)) of a run without a
                part, mm (its points': it is moved to lie where a part would).
            rotary: a turn (live or imported): its growing surface zips angular
                profiles round the axis instead of strips along a stage.

        Raises:
            stripescan.parts.PartError: unknown part.
            ValueError: a band that is not lo < hi.
        """
        lo, hi = (float(v) for v in band_px)
        if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
            raise ValueError(f"band_px: must be (lo, hi) with lo < hi, got {tuple(band_px)}")
        size_mm, z_range, offset = self._extent(part_name, bounds_mm, rotary=rotary)
        server = self._need_server()
        with self._lock:
            if run_id in self._runs:
                self._drop_run(run_id)
            self._evict()
            node = f"/runs/{node_name(run_id)}"
            z_lo, z_hi = z_range
            run = RunState(
                run_id=run_id,
                label=label or run_id,
                part_name=part_name,
                node=node,
                color_index=run_color_index(run_id),
                size_mm=size_mm,
                z_range_mm=(z_lo, z_hi),
                offset_mm=offset,
                band_px=(lo, hi),
                frame=server.scene.add_frame(node, show_axes=False, visible=False),
                label_node=server.scene.add_label(
                    f"{node}/label", label or run_id,
                    position=(0.0, -4.0 * MM, z_hi * MM), anchor="top-center",
                    visible=False,
                ),
            )
            run.live_grid_mm = live_grid_mm(run.size_mm, self._max_surface_faces)
            run.rotary = rotary
            self._add_reference_and_checkbox(server, run)
            self._runs[run_id] = run
            self._show(server, [run_id], "overlay")

    def _extent(self, part_name: str | None, bounds_mm: Bounds | None, *, rotary: bool = False,
                ) -> tuple[tuple[float, float], tuple[float, float], tuple[float, float]]:
        """(size_mm, z_range_mm, offset_mm) of a run: its part's, else its bounds' (moved
        so that x is centred and y starts at 0, as a part lies); a turn of a part (its
        object frame's origin on the axis) is moved to the middle of the part's footprint."""
        if part_name is not None:
            part = load_part(part_name, parts_dir=self._parts_dir)
            sx, sy = float(part.size_mm[0]), float(part.size_mm[1])
            return ((sx, sy), (0.0, max(float(part.z_max_mm), 1.0)),
                    (0.0, sy / 2.0 if rotary else 0.0))
        if bounds_mm is None:
            raise ValueError("a run without a part needs its bounds_mm")
        (x0, x1), (y0, y1), (z0, z1) = (tuple(map(float, b)) for b in bounds_mm)
        return ((max(x1 - x0, 1.0), max(y1 - y0, 1.0)), (min(z0, 0.0), max(z1, z0 + 1.0)),
                (-(x0 + x1) / 2.0, -y0))

    def _add_reference_and_checkbox(self, server: viser.ViserServer, run: RunState) -> None:
        """The run's faint true surface and its checkbox in the panel (under the lock)."""
        if run.part_name is not None and not run.rotary:  # a turn's truth is no height field
            vertices_m, faces = self._reference_mesh(run.part_name)
            run.reference = server.scene.add_mesh_simple(
                f"{run.node}/reference", vertices_m, faces, color=REFERENCE_RGB, opacity=0.25,
                side="double", cast_shadow=False, receive_shadow=False,
                visible=self._show_reference,
            )
        with self._runs_folder:
            run.checkbox = server.gui.add_checkbox(
                run.label, False,
                hint=f"run {run.run_id}, part {run.part_name or 'none'}",
            )
        run.checkbox.on_update(lambda _: self._on_run_toggled())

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
        surface's faces (given and drawn), its x offset (mm) in the layout and its
        ASW band (px), its name (the panel's checkbox) and colour (RGB, colour by run),
        and the point and face budgets (``points_shown`` is what was sent: at most
        ``points_budget``, the points still queued not counted)."""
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
                        "points_shown": sum(len(c[shown_slice(k, r.stride)])
                                            for k, c in enumerate(r.chunks_m)),
                        "points_budget": self._max_points_shown,
                        "faces_budget": self._max_surface_faces,
                        "chunks": len(r.chunks_m),
                        "updates": r.updates,
                        "ended": r.ended,
                        "surface": r.surface_m is not None,
                        "reference": r.reference is not None,
                        "surface_faces": 0 if r.surface_m is None else len(r.surface_m[1]),
                        "surface_faces_in": r.surface_faces_in,
                        "surface_live_patches": len(r.live_patches),
                        "surface_live_faces": sum(len(p[2]) for p in r.live_patches),
                        "offset_mm": float(r.frame.position[0]) / MM,
                        "band_px": r.band_px,
                        "name": r.label,
                        "checkbox": None if r.checkbox is None else r.checkbox.label,
                        "color": run_color(r.color_index),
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


def client_index_path() -> Path:
    """viser's own web client (one self-contained HTML file), for a server that serves
    it itself and passes its websocket through (the workstation's ``/viewer/``)."""
    return Path(viser.__file__).resolve().parent / "client" / "build" / "index.html"
