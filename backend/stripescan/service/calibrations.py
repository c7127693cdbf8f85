"""The workstation's calibrations, kept on disk under ``<data_dir>/calibrations/``.

One folder per calibration, named by its id (uuid4 hex, like the runs):

- ``calibration.json``: the result (:meth:`CalibrationResult.to_dict`), loadable by
  :meth:`Calibration.load` (the scan path) and by ``stripescan scan --calibration``;
- ``manifest.json`` and the images it names (uploaded, or rendered by the simulator,
  with its ``truth.json``);
- ``views.json``: what the calibration page draws: each view's detected corners and,
  for laser views, the stripe centres used (pixels), and the source ("simulated" or
  "upload");
- ``points.json``: the laser points the plane fit used (camera frame, mm) and their
  signed distances from the plane (mm).

A calibration is made in a hidden ``.incoming-<id>`` folder and renamed into place
when it is complete, so a listing never sees half a calibration and a refused one
leaves nothing behind (a server killed meanwhile leaves a hidden folder, removed at
the next start). ``active.json`` names the calibration new scans use by default
(none: the rig's own). The first calibration with a laser plane becomes the
default by itself; once the operator has chosen one (or the rig's own), a new
calibration waits to be activated.

Each calibration is also recorded in the history (``Store.calibrations``: its listing
and calibration.json, by station), so the stations of a shared history list each
other's; another station's is read-only here (its views stay on its station). The
folder is the truth: a calibration the history could not take is recorded at the
next start (:meth:`CalibrationStore.share`).
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import threading
from dataclasses import replace
from pathlib import Path
from typing import Any

from stripescan import atomic
from stripescan.calibrate import CalibrationResult, write_calibration
from stripescan.geometry.calibration import Calibration
from stripescan.geometry.sensorprofile import DEFAULT_PROFILE, SensorProfile
from stripescan.service.errors import InvalidRequest, NotFound, Unavailable
from stripescan.store import (
    DB_ERRORS,
    CalibrationBook,
    TransitionError,
    db_message,
    is_run_id,
    new_run_id,
)

log = logging.getLogger(__name__)

CALIBRATIONS_DIR = "calibrations"
ACTIVE_FILE = "active.json"
INCOMING_PREFIX = ".incoming-"
RIG = "rig"
"""The name of the rig's own calibration (a scan's ``calibration``, an activation)."""


def write_json(path: Path, data: Any) -> None:
    """Write ``data`` as compact JSON, atomically (:mod:`stripescan.atomic`)."""
    atomic.write_json(path, data, indent=None)


def _round(values: Any, digits: int) -> Any:
    return [[round(float(v), digits) for v in row] for row in values]


class CalibrationStore:
    """The calibrations of one data directory and which one is active.

    Args:
        data_dir: the workstation's data directory.
        book: the history's calibrations (None: none recorded, none of other stations).
    """

    def __init__(self, data_dir: Path, book: CalibrationBook | None = None) -> None:
        self.book = book
        self.root = Path(data_dir) / CALIBRATIONS_DIR
        self.root.mkdir(parents=True, exist_ok=True)
        self._lock = threading.Lock()
        self.making = threading.Lock()
        """Held while a calibration is made: one at a time (service/calibrating.py)."""
        self.stopping = threading.Event()
        """Set when the service stops: a calibration made meanwhile is not committed."""
        self.sweep()

    def sweep(self) -> None:
        """Remove half-made calibrations (a server killed mid-way, or stopped: shutdown)."""
        for left in self.root.glob(f"{INCOMING_PREFIX}*"):
            shutil.rmtree(left, ignore_errors=True)

    # -- reading ------------------------------------------------------------------------

    def ids(self) -> list[str]:
        """Ids of the complete calibrations, newest first."""
        found = [p for p in self.root.iterdir()
                 if is_run_id(p.name) and (p / "calibration.json").is_file()]
        found.sort(key=lambda p: (p / "calibration.json").stat().st_mtime, reverse=True)
        return [p.name for p in found]

    def folder(self, cal_id: str) -> Path:
        """The folder of a calibration (NotFound: no such calibration)."""
        if is_run_id(cal_id):
            path = self.root / cal_id
            if (path / "calibration.json").is_file():
                return path
        other = self._other(cal_id)
        if other is not None:
            raise NotFound(f"calibration {cal_id} was made on station {other!r}: its views "
                           "and images are kept there; it is used on that station")
        raise NotFound(f"calibration {cal_id!r} not found")

    def _other(self, cal_id: str) -> str | None:
        """The station of another station's calibration of that id (None: none)."""
        if self.book is None or not is_run_id(cal_id):
            return None
        try:
            row = self.book.get(cal_id)
        except DB_ERRORS:
            return None
        return row.station if row is not None and row.station != self.book.station else None

    def listing(self, cal_id: str) -> dict[str, Any]:
        """What the list shows of one of this station's calibrations (``active`` aside)."""
        data = self.read(cal_id)
        views = self.read(cal_id, "views.json")
        return {"id": cal_id, "created": data.get("created"), "source": views.get("source"),
                "rms_px": data["rms_px"], "plane_sigma_mm": data.get("plane_sigma_mm"),
                "views_used": data["views_used"], "views": len(data["per_view"]),
                "laser_plane": data.get("laser_plane_camera") is not None,
                "station": self.book.station if self.book is not None else ""}

    def others(self) -> list[dict[str, Any]]:
        """The other stations' calibrations of a shared history, as the list shows them
        (none when the history does not answer)."""
        if self.book is None:
            return []
        try:
            rows = self.book.list(others=True)
        except DB_ERRORS as exc:
            log.warning("the other stations' calibrations are not listed: %s", db_message(exc))
            return []
        return [{**r.summary, "station": r.station, "active": False} for r in rows]

    def share(self, cal_id: str | None = None) -> None:
        """Record this station's calibrations (``cal_id``, else every one the history
        lacks) in the history; a history that does not answer is logged, not raised."""
        if self.book is None:
            return
        try:
            wanted = [cal_id] if cal_id is not None else sorted(set(self.ids()) - self.book.ids())
            for one in wanted:
                listing = self.listing(one)
                self.book.save(one, listing["created"] or "", listing, self.read(one))
        except DB_ERRORS as exc:
            log.warning("calibrations not recorded in the history yet (at the next start): %s",
                        db_message(exc))

    def read(self, cal_id: str, name: str = "calibration.json") -> dict[str, Any]:
        """One of a calibration's JSON files, parsed."""
        data: dict[str, Any] = json.loads((self.folder(cal_id) / name).read_text())
        return data

    def calibration(self, cal_id: str) -> Calibration | None:
        """What a scan triangulates with (None: a camera-only calibration)."""
        data = self.read(cal_id)
        return Calibration.from_dict(data) if data.get("laser_plane_camera") else None

    def ref(self, cal_id: str) -> dict[str, Any]:
        """How a run names the calibration it used: ``{"id", "rms_px", "plane_sigma_mm"}``."""
        data = self.read(cal_id)
        return {"id": cal_id, "rms_px": data.get("rms_px"),
                "plane_sigma_mm": data.get("plane_sigma_mm")}

    @property
    def active_id(self) -> str | None:
        """The calibration new scans use by default (None: the rig's own)."""
        path = self.root / ACTIVE_FILE
        try:
            cal_id = json.loads(path.read_text()).get("id")
        except (OSError, ValueError, AttributeError):
            return None
        if not isinstance(cal_id, str) or not (self.root / cal_id / "calibration.json").is_file():
            return None
        return cal_id

    def active_profile(self) -> tuple[SensorProfile, str]:
        """The sensor profile new scans use and where it comes from: the active
        calibration's ``sensor_profile``; without one, the default thresholds at the
        active calibration's image size; with no active calibration, the default
        (the simulated sensor's)."""
        return self.profile_of(self.active_id)

    def profile_of(self, cal_id: str | None) -> tuple[SensorProfile, str]:
        """The sensor profile of calibration ``cal_id`` and where it comes from, as
        :meth:`active_profile` (None: the default)."""
        if cal_id is None:
            return DEFAULT_PROFILE, "default"
        try:
            data = self.read(cal_id)
            if data.get("sensor_profile") is not None:
                return SensorProfile.from_dict(data["sensor_profile"]), f"calibration {cal_id}"
            camera = data["camera"]
            sized = replace(DEFAULT_PROFILE, width_px=int(camera["width"]),
                            height_px=int(camera["height"]))
        except (OSError, ValueError, KeyError, TypeError):
            return DEFAULT_PROFILE, "default"
        return sized, f"calibration {cal_id} (no sensor profile: default thresholds)"

    # -- writing ------------------------------------------------------------------------

    def incoming(self) -> Path:
        """A new hidden folder to make a calibration in (:meth:`commit` or :meth:`discard`)."""
        path = self.root / f"{INCOMING_PREFIX}{new_run_id()}"
        path.mkdir()
        return path

    @staticmethod
    def discard(incoming: Path) -> None:
        shutil.rmtree(incoming, ignore_errors=True)

    def commit(self, incoming: Path, result: CalibrationResult, *, source: str,
               images: list[dict[str, Any]]) -> str:
        """Write the result files into ``incoming`` and move it into place; its new id.

        Args:
            incoming: the folder holding the manifest and its images.
            result: the calibration made from them.
            source: "simulated" or "upload".
            images: per manifest view, ``{"image", "laser"}``: its board and laser
                image names (laser None for a board view).
        """
        write_calibration(result, incoming / "calibration.json")
        views = []
        for i, names in enumerate(images):
            corners = result.corners_px[i] if i < len(result.corners_px) else None
            stripe = result.stripes_px.get(i)
            views.append({**names,
                          "corners_px": None if corners is None else _round(corners, 3),
                          "stripe_px": None if stripe is None else _round(stripe, 3)})
        write_json(incoming / "views.json", {"source": source, "views": views})
        points, residuals = result.laser_points, []
        if result.laser_plane_camera is not None and points.shape[0]:
            normal, d_mm = result.laser_plane_camera
            residuals = [round(float(r), 5) for r in points @ normal - d_mm]
        write_json(incoming / "points.json", {"points_mm": _round(points, 4),
                                              "residuals_mm": residuals})
        cal_id = incoming.name.removeprefix(INCOMING_PREFIX)
        if self.stopping.is_set():  # the request was answered 503: keep nothing
            raise Unavailable("the workstation is shutting down: the calibration was not kept")
        os.replace(incoming, self.root / cal_id)
        with self._lock:  # the first calibration the workstation makes is its default,
            # until the operator chooses (then active.json exists, also for the rig's own)
            if result.laser_plane_camera is not None and not (self.root / ACTIVE_FILE).exists():
                write_json(self.root / ACTIVE_FILE, {"id": cal_id})
        self.share(cal_id)
        return cal_id

    def resolve(self, name: str | None, motion: str | None = None) -> str:
        """The calibration a new run uses: an id, or ``"rig"`` for the rig's own.

        Args:
            name: None (the active one when it has the run's ``motion``, else the rig's
                own), ``"rig"``, or an id.
            motion: the run's, "linear" or "rotary" (a turntable's); None: any.

        Raises:
            InvalidRequest: an unknown id, a camera-only calibration, or one of the other
                motion (422).
        """
        if name is None:
            active = self.active_id
            if active is None:
                return RIG
            cal = self.calibration(active)
            return active if cal is not None and motion in (None, cal.motion) else RIG
        if name == RIG:
            return RIG
        try:
            calibration = self.calibration(name)
        except NotFound:
            known = [*self.ids()[:5], RIG]
            raise InvalidRequest("calibration", f"unknown calibration {name!r} (known: "
                                 f"{', '.join(known)})") from None
        if calibration is None:
            raise InvalidRequest("calibration", f"calibration {name} has no laser plane (a "
                                 "camera-only manifest): scans cannot use it")
        if motion not in (None, calibration.motion):
            raise InvalidRequest("calibration", f"calibration {name} is {calibration.motion}:"
                                 f" a {motion} scan cannot use it")
        return name

    def activate(self, cal_id: str | None) -> None:
        """Make ``cal_id`` the default of new scans (None: the rig's own calibration).

        Raises:
            NotFound: no such calibration.
            TransitionError: a camera-only calibration (no laser plane): 409.
        """
        with self._lock:
            if cal_id is not None:
                self.folder(cal_id)
                if self.calibration(cal_id) is None:
                    raise TransitionError(f"calibration {cal_id} has no laser plane (a "
                                          "camera-only manifest): scans cannot use it")
            write_json(self.root / ACTIVE_FILE, {"id": cal_id})

    def delete(self, cal_id: str, *, in_use: list[str]) -> Path:
        """Delete a calibration: its folder is moved out of the listing and answered,
        for the caller to remove (:meth:`discard`) once it holds no lock.

        Args:
            cal_id: the calibration.
            in_use: ids of queued or running scans that use it.

        Raises:
            NotFound: no such calibration.
            TransitionError: it is the active one, or a queued or running scan uses it (409).
        """
        with self._lock:
            folder = self.folder(cal_id)
            if self.active_id == cal_id:
                raise TransitionError(f"calibration {cal_id} is the active one: activate "
                                      "another (or the rig's own) before deleting it")
            if in_use:
                raise TransitionError(f"calibration {cal_id} is used by scan {in_use[0]}, "
                                      "queued or running: delete it when the scan has ended")
            trash = self.root / f"{INCOMING_PREFIX}{new_run_id()}"
            os.replace(folder, trash)  # gone from the listing at once
        if self.book is not None:
            try:
                self.book.delete(cal_id)
            except DB_ERRORS as exc:
                log.warning("calibration %s deleted, but still in the history: %s", cal_id,
                            db_message(exc))
        return trash
