"""Reads of a run's heavy files: its height map (cached), its exports (bounded), and
putting a stored run back into the 3D view.

A height map of a 1.5 M-point cloud costs about 0.7 s and 130 MB to make, so each is
made once per run, cell and cloud version and kept (:class:`HeightMaps`, the JSON of
the last :data:`HEIGHTMAPS_KEPT`); two requests for one map at once make it once.
``cloud.csv`` is streamed from the memory-mapped cloud.ply, one chunk of points at a
time; ``mesh.stl`` reads its mesh whole and writes its facets a chunk at a time. At most
:data:`EXPORTS_AT_ONCE` exports are under way, one more is 429 (Retry-After).
"""

from __future__ import annotations

import itertools
import threading
from collections import OrderedDict
from collections.abc import Iterator
from typing import TYPE_CHECKING, Literal

import numpy as np

from stripescan.geometry.export import chunked_points_csv, stl_chunks
from stripescan.geometry.ply import iter_ply_points, read_ply_mesh, read_ply_points
from stripescan.service import profiling
from stripescan.service.errors import NotFound, Unavailable
from stripescan.service.work import BUSY_RETRY_S, Busy
from stripescan.store import RunRow

if TYPE_CHECKING:
    from stripescan.service.manager import ScanManager

HEIGHTMAPS_KEPT = 16
"""Height maps kept (as JSON, each up to a few MB); the least recently used beyond go."""
EXPORTS_AT_ONCE = 2
"""Exports under way at once: each costs a core while it formats its text."""
EXPORTS_BUSY = "two exports are under way: try again when one has ended"


class HeightMaps:
    """The height maps of one workstation's runs, made once each (``app.state``)."""

    def __init__(self, kept: int = HEIGHTMAPS_KEPT) -> None:
        self.kept = kept
        self._guard = threading.Lock()
        self._maps: OrderedDict[tuple[str, float | None, int, int], bytes] = OrderedDict()
        self._making: dict[tuple[str, float | None, int, int], threading.Lock] = {}

    def json(self, manager: ScanManager, run_id: str, cell_mm: float | None) -> bytes:
        """The run's height map (:func:`profiling.heightmap`) as JSON bytes.

        Raises:
            NotFound: unknown run or no cloud.ply (404). TransitionError: no points (409).
        """
        _, path = manager.file(run_id, "cloud.ply")
        try:
            stat = path.stat()
        except FileNotFoundError:
            raise NotFound(f"scan {run_id} has no file 'cloud.ply' (it was deleted)") from None
        key = (run_id, cell_mm, stat.st_mtime_ns, stat.st_size)
        with self._guard:
            making = self._making.setdefault(key, threading.Lock())
        with making:  # one request makes it, the others wait and take it
            with self._guard:
                if key in self._maps:
                    self._maps.move_to_end(key)
                    return self._maps[key]
            try:
                data = profiling.heightmap(manager, run_id, cell_mm).model_dump_json().encode()
            finally:
                with self._guard:
                    self._making.pop(key, None)
            with self._guard:
                self._maps[key] = data
                while len(self._maps) > self.kept:
                    self._maps.popitem(last=False)
        return data


class ExportSlots:
    """At most ``slots`` exports at once (``app.state.exports``); one more is 429."""

    def __init__(self, slots: int = EXPORTS_AT_ONCE) -> None:
        self._slots = threading.BoundedSemaphore(slots)

    def export(self, manager: ScanManager, run_id: str, source: str,
               name: str) -> Iterator[str | bytes]:
        """``mesh.stl`` (byte chunks) or ``cloud.csv`` (text chunks) made from the run's
        ``source`` PLY (404 when the run has none yet); the slot is held until the
        last chunk is made (or the client has gone).

        Raises:
            Busy: every slot is taken (429).
        """
        if not self._slots.acquire(blocking=False):
            raise Busy(EXPORTS_BUSY, retry_after_s=BUSY_RETRY_S)
        try:
            _, path = manager.file(run_id, source)
            body: Iterator[str] | Iterator[bytes]
            if name == "mesh.stl":
                body = stl_chunks(*read_ply_mesh(path))  # read and checked now
            else:
                chunks = iter_ply_points(path)
                first = next(chunks)  # opened now: a missing or broken file is refused here
                body = chunked_points_csv(itertools.chain([first], chunks))
        except FileNotFoundError:
            self._slots.release()
            raise NotFound(f"scan {run_id} has no file {source!r} (it was deleted)") from None
        except BaseException:
            self._slots.release()
            raise
        return self._held(body)

    def _held(self, chunks: Iterator[str] | Iterator[bytes]) -> Iterator[str | bytes]:
        try:
            yield from chunks
        finally:
            self._slots.release()


def show_in_viewer(manager: ScanManager, ids: list[str],
                   layout: Literal["overlay", "side_by_side"]) -> tuple[list[str], list[str]]:
    """Show runs in the 3D view, re-adding from their files the ones it dropped.

    Returns:
        (shown, missing): missing runs are unknown or have no cloud.ply yet.
    """
    viewer = manager.viewer
    if viewer is None:
        raise Unavailable("the 3D view is off in this workstation's settings")
    for run_id in ids:
        row = manager.store.get(run_id)
        if row is None:
            raise NotFound(f"scan {run_id!r} not found")
        if not viewer.has_run(run_id):
            _reload_into_viewer(manager, row)
    missing = [i for i in ids if not viewer.has_run(i)]
    shown = [i for i in ids if i not in missing]
    if shown:
        missing += viewer.show_runs(shown, layout)
    return [i for i in shown if i not in missing], missing


def _reload_into_viewer(manager: ScanManager, row: RunRow) -> None:
    """Put a stored run back into the 3D view from its cloud.ply and mesh.ply."""
    cloud = manager.store.file_path(row.id, "cloud.ply")
    if cloud is None:
        return
    try:
        points, props = read_ply_points(cloud)
    except (OSError, ValueError, KeyError):
        return
    asw = np.asarray(props.get("asw_px", np.zeros(len(points))), dtype=np.float64)
    mesh_path = manager.store.file_path(row.id, "mesh.ply")
    mesh = None
    if mesh_path is not None:
        try:
            mesh = read_ply_mesh(mesh_path)
        except (OSError, ValueError, KeyError):
            mesh = None
    manager.publisher.show_stored(row, points, asw, mesh)
