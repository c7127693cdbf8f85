"""The flusher thread of the 3D view: queued points out, the growing surface in strips.

Every :data:`~stripescan.viewer._run.LIVE_PATCH_PROFILES` profiles the flusher
triangulates the new ones together with the last profile of the previous strip
(:func:`stripescan.geometry.strip_surface`), outside the lock, and adds the strip.
"""

from __future__ import annotations

import logging
import time

import numpy as np
import numpy.typing as npt

from stripescan.geometry import ring_strip, strip_surface
from stripescan.viewer._base import ViewerBase
from stripescan.viewer._run import (
    LIVE_PATCH_INTERVAL_S,
    LIVE_PATCH_MAX_PROFILES,
    LIVE_PATCH_PROFILES,
    MM,
    RunState,
)

log = logging.getLogger(__name__)


class LiveSurface(ViewerBase):
    """The flusher: points at most every ``min_update_interval_s``, strips of surface."""

    def _flush_loop(self) -> None:
        tick = max(min(self._min_interval_s / 4.0, 0.05), 0.01)
        while not self._stop_event.wait(tick):
            jobs: list[tuple[RunState, list[npt.NDArray[np.float64]]]] = []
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

    def _take_live_job(self, run: RunState, now: float) -> list[npt.NDArray[np.float64]] | None:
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

    def _grow_surface(self, run: RunState, profiles: list[npt.NDArray[np.float64]]) -> None:
        """Triangulate one strip (outside the lock) and add it to the scene."""
        try:
            try:
                grow = ring_strip if run.rotary else strip_surface
                strip = grow(profiles, run.live_grid_mm)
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
