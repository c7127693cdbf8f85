"""The 3D view's state and the scene nodes of its runs' clouds and surfaces."""

from __future__ import annotations

import threading
import time
from typing import Any

import numpy as np
import numpy.typing as npt
import viser

from stripescan.geometry import grid_mesh
from stripescan.parts import PartDirs, load_part
from stripescan.viewer._colors import height_colors, run_color, width_colors
from stripescan.viewer._run import (
    CHUNK_POINTS,
    MM,
    REFERENCE_CELL_MM,
    SURFACE_RGB,
    ColorBy,
    Layout,
    RunState,
)


def shown_slice(k: int, stride: int) -> slice:
    """The points of chunk k the view draws: those whose index in the whole run is a
    multiple of ``stride`` (chunks hold :data:`CHUNK_POINTS` each but the last), so a run
    of n points draws ceil(n / stride) of them, at most the budget."""
    return slice((-k * CHUNK_POINTS) % stride, None, stride)


class ViewerBase:
    """The viewer's state (guarded by its lock) and what sends a run's nodes; the
    arguments are :class:`~stripescan.viewer.SceneViewer`'s."""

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
        parts_dir: PartDirs = None,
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
        self._parts_dir = parts_dir
        self._requested_port = port
        self._min_interval_s = min_update_interval_s
        self._max_runs = max_runs
        self._point_size_mm = point_size_mm
        self._max_points_shown = max_points_shown
        self._points_ceiling = max_points_shown  # the panel's slider only lowers the budget
        self._max_surface_faces = max_surface_faces
        self._verbose = verbose
        self._lock = threading.RLock()
        self._server: viser.ViserServer | None = None
        self._runs: dict[str, RunState] = {}
        self._shown: list[str] = []
        self._layout: Layout = "overlay"
        self._color_by: ColorBy = "height"
        self._show_points = True
        self._show_surface = True
        self._show_reference = True
        self._references: dict[str, tuple[npt.NDArray[np.float32], npt.NDArray[np.uint32]]] = {}
        self._stop_event = threading.Event()
        self._flusher: threading.Thread | None = None
        self._legend: Any = None
        self._stage: Any = None
        self._runs_folder: Any = None
        self._layout_dropdown: Any = None
        self._color_dropdown: Any = None
        self._syncing_gui = False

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

    def _need_server(self) -> viser.ViserServer:
        server = self._server
        if server is None:
            raise RuntimeError("the 3D viewer is not running: call start() first")
        return server

    def _need_run(self, run_id: str) -> RunState:
        try:
            return self._runs[run_id]
        except KeyError:
            raise KeyError(f"run {run_id!r} is not in the 3D view: call begin_run first") from None

    def _reference_mesh(
        self, part_name: str
    ) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.uint32]]:
        cached = self._references.get(part_name)
        if cached is None:
            part = load_part(part_name, parts_dir=self._parts_dir)
            vertices, faces = grid_mesh(part.height, part.size_mm, cell_mm=REFERENCE_CELL_MM)
            cached = ((vertices * MM).astype(np.float32), faces.astype(np.uint32))
            self._references[part_name] = cached
        return cached

    def _colors(self, run: RunState, k: int) -> npt.NDArray[np.uint8]:
        """Colours of the drawn points (:func:`shown_slice`) of chunk k."""
        pick = shown_slice(k, run.stride)
        pts = run.chunks_m[k][pick]
        if self._color_by == "height":
            return height_colors(pts[:, 2] / MM, z_range_mm=run.z_range_mm)
        if self._color_by == "asw":
            return width_colors(run.chunks_asw[k][pick], band_px=run.band_px)
        rgb = np.array(run_color(run.color_index), dtype=np.uint8)
        return np.broadcast_to(rgb, (len(pts), 3)).copy()

    def _flush(self, server: viser.ViserServer, run: RunState) -> None:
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
                f"{run.node}/cloud/{k}", run.chunks_m[k][shown_slice(k, run.stride)],
                self._colors(run, k),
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

    def _surface_color(self, run: RunState) -> tuple[int, int, int]:
        return run_color(run.color_index) if self._color_by == "run" else SURFACE_RGB

    def _add_surface_mesh(self, server: viser.ViserServer, run: RunState, name: str,
                          vertices_m: npt.NDArray[np.float32],
                          faces: npt.NDArray[np.uint32]) -> Any:
        return server.scene.add_mesh_simple(
            f"{run.node}/{name}", vertices_m, faces, color=self._surface_color(run),
            side="double", cast_shadow=False, receive_shadow=False, visible=self._show_surface,
        )

    def _send_surface(self, server: viser.ViserServer, run: RunState) -> None:
        assert run.surface_m is not None
        run.surface = self._add_surface_mesh(server, run, "surface", *run.surface_m)

    def _send_live_patch(self, server: viser.ViserServer, run: RunState, k: int,
                         vertices_m: npt.NDArray[np.float32],
                         faces: npt.NDArray[np.uint32]) -> Any:
        return self._add_surface_mesh(server, run, f"surface_live/{k}", vertices_m, faces)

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
