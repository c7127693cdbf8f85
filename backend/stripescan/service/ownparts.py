"""The operator's own parts, kept under ``<data_dir>/parts/`` (``Settings.own_parts_dir``).

An upload (``POST /api/parts``, ``stripescan parts add``) is an STL or a height map and
a material preset (:mod:`stripescan.parts.upload`); it becomes ``<name>.toml`` and
``<name>.npy`` there, and the workstation lists, scans and compares it like a sample
part (``Settings.part_dirs``). A name taken by any part is refused (409); only own
parts can be deleted, and not while a queued or running scan uses one (409).

The part must fit the sensor: its width within the laser line the camera sees at the
part's height, its height within the camera's view above the stage (the simulated
sensor's true calibration, :func:`sensor_envelope`).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np

from stripescan.devices import SIMULATED_CALIBRATION
from stripescan.parts import Part, list_parts
from stripescan.parts.upload import (
    Envelope,
    PartSpec,
    UploadError,
    centred_mesh,
    check_spec,
    heightmap_heights,
    read_stl,
    stl_heights,
    write_part,
)
from stripescan.service.errors import InvalidRequest, NotFound, Unavailable
from stripescan.settings import Settings
from stripescan.store import ACTIVE, Store, TransitionError

HEIGHTMAP_SUFFIXES = (".png", ".npy")
"""Height maps; every other file is read as an STL."""
SHUTTING_DOWN = "the workstation is shutting down: the part was not added, send it again"


def sensor_envelope() -> Envelope:
    """The laser line's visible length at each height above the stage, from the rig's true
    calibration: the plane points of the image's first and last columns, row by row."""
    cal = SIMULATED_CALIBRATION
    rows = np.arange(cal.height, dtype=np.float64)
    left = cal.pixel_to_laser_plane(rows, np.zeros_like(rows))
    right = cal.pixel_to_laser_plane(rows, np.full_like(rows, cal.width - 1.0))
    z = (left[:, 2] + right[:, 2]) / 2
    width = np.abs(right[:, 0] - left[:, 0])
    order = np.argsort(z)
    keep = z[order] >= 0
    return Envelope(z_mm=z[order][keep], width_mm=width[order][keep])


@dataclass(frozen=True)
class Upload:
    """An uploaded geometry file and what goes with it.

    Attributes:
        file_name: the file's name (its suffix decides: .png/.npy height map, else STL).
        data: the file's bytes.
        spec: the part's name, material, pitch, range and description.
        height_mm: a PNG height map's full-scale height, mm.
    """

    file_name: str
    data: bytes
    spec: PartSpec
    height_mm: float | None = None


def is_heightmap(file_name: str) -> bool:
    return file_name.lower().endswith(HEIGHTMAP_SUFFIXES)


_FIELDS = frozenset({"name", "material", "pitch_mm", "height_mm", "scan.start_mm/stop_mm",
                     "scan.step_mm"})
"""Fields an UploadError may name first; any other message is about the file."""


def is_own(part: Part, settings: Settings) -> bool:
    """Whether the part is one of the operator's (kept in ``own_parts_dir``)."""
    return part.source is not None and (
        part.source.resolve().parent == settings.own_parts_dir.resolve())


class OwnParts:
    """The operator's own parts of one workstation (``app.state.own_parts``).

    Its lock is held only to check a name and to write or delete a part's files, never
    across the parsing or rasterising of an upload (seconds for a large STL), so a
    DELETE or a scan POST waits for a file write at most (docs/architecture.md, "Locks").

    Args:
        settings: where the parts are (``part_dirs``, ``own_parts_dir``), the limits.
    """

    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        self._lock = threading.Lock()
        self._adding: set[str] = set()
        """Names of uploads being rasterised: taken, for a second upload of the name."""
        self._envelope: Envelope | None = None

    def envelope(self) -> Envelope:
        """:func:`sensor_envelope`, computed once."""
        if self._envelope is None:
            self._envelope = sensor_envelope()
        return self._envelope

    def add(self, upload: Upload, *, stop: threading.Event | None = None) -> Part:
        """Make an own part from an upload and keep it in ``settings.own_parts_dir``;
        nothing is written once ``stop`` is set (a shutdown).

        Raises:
            InvalidRequest: a bad file, name, material, pitch or range (the message says).
            TransitionError: the name is taken by another part (409).
            Unavailable: ``stop`` was set before the part was written (503).
        """
        spec = upload.spec
        try:
            check_spec(spec)
            self._reserve(spec.name)
            try:
                z, mesh = self._heights(upload)
                with self._lock:
                    if stop is not None and stop.is_set():
                        raise Unavailable(SHUTTING_DOWN)
                    return write_part(self.settings.own_parts_dir, spec, z,
                                      envelope=self.envelope(), mesh=mesh)
            finally:
                with self._lock:
                    self._adding.discard(spec.name)
        except UploadError as exc:
            head, _, rest = str(exc).partition(": ")
            if head in _FIELDS:
                raise InvalidRequest(head, rest) from None
            raise InvalidRequest("file", str(exc)) from None

    def _reserve(self, name: str) -> None:
        with self._lock:
            if name in self._adding or name in list_parts(parts_dir=self.settings.part_dirs):
                raise TransitionError(f"part {name!r} exists: choose another name "
                                      "(or delete the own part of that name first)")
            self._adding.add(name)

    def _heights(self, upload: Upload) -> tuple[np.ndarray, np.ndarray | None]:
        """The upload's height grid, and an STL's triangles in the part's frame (kept so
        that the part can turn; None for a height map)."""
        if is_heightmap(upload.file_name):
            return heightmap_heights(upload.data, file_name=upload.file_name,
                                     height_mm=upload.height_mm), None
        triangles = read_stl(upload.data, max_triangles=self.settings.max_part_triangles)
        return (stl_heights(triangles, cell_mm=upload.spec.cell_mm),
                centred_mesh(np.asarray(triangles, dtype=np.float64).reshape(-1, 3, 3)))

    def delete(self, name: str, *, store: Store, queue_lock: threading.RLock) -> None:
        """Delete an own part (its manifest and grid) and its recipes.

        Args:
            name: the part.
            store: the run database (which scans are queued or running, the recipes).
            queue_lock: the run queue's lock, taken inside this one (never the other way
                round) so no scan of the part is queued meanwhile: a scan POST checks
                its part under it.

        Raises:
            NotFound: no such part.
            TransitionError: a sample part, or one a queued or running scan uses (409).
        """
        settings = self.settings
        if name not in list_parts(parts_dir=settings.part_dirs):
            raise NotFound(f"unknown part {name!r}")
        manifest = settings.own_parts_dir / f"{name}.toml"
        if not manifest.is_file():
            raise TransitionError(f"part {name!r} is one of the workstation's parts: only "
                                  "parts the operator added can be deleted")
        with self._lock, queue_lock:
            for run_id in store.ids_in(ACTIVE):
                row = store.get(run_id)
                if row is not None and row.config.get("part") == name:
                    raise TransitionError(f"part {name!r} is used by scan {run_id}, queued "
                                          "or running: delete it when the scan has ended")
            manifest.unlink(missing_ok=True)
            manifest.with_suffix(".npy").unlink(missing_ok=True)
            manifest.with_suffix(".stl").unlink(missing_ok=True)
            store.recipes.delete_part(name)


def add_part(upload: Upload, *, settings: Settings) -> Part:
    """:meth:`OwnParts.add` on the parts of ``settings`` (the CLI's ``parts add``)."""
    return OwnParts(settings).add(upload)
