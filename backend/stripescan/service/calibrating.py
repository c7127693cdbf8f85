"""Making a calibration in the workstation: from uploaded images or the simulator.

One calibration is made at a time (it reads tens of images and takes seconds); a
second request meanwhile is refused (503, Retry-After) rather than slowing both.
Callers run these functions in a worker thread, never on the event loop.
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterable
from pathlib import Path
from typing import Any, BinaryIO

import cv2
import numpy as np

from stripescan.calibrate import CalibrationError, run_calibration
from stripescan.calibrate.simulated import render_calibration_set
from stripescan.devices import rig_kind
from stripescan.service.calibrations import CalibrationStore
from stripescan.service.errors import InvalidRequest, NotFound, Unavailable
from stripescan.store import TransitionError

BUSY = "a calibration is being made: try again in a few seconds"
BUSY_RETRY_S = 5
IMAGE_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,127}$")
RESERVED = frozenset({"manifest.json", "calibration.json", "views.json", "points.json",
                      "truth.json"})
MAX_MANIFEST_BYTES = 1024 * 1024
IMAGE_KEYS = ("board", "laser", "laser_off")
STRIPE_BGR = (255, 0, 255)

def render_simulated_set(out_dir: Path, *, seed: int, board_views: int,
                         laser_views: int) -> Path:
    """Render the simulator's calibration targets into ``out_dir``; the manifest's path."""
    return render_calibration_set(out_dir, seed=seed, board_views=board_views,
                                  laser_views=laser_views)


def _calibrate(store: CalibrationStore, incoming: Path, manifest: Path, source: str) -> str:
    """Calibrate from ``manifest`` in ``incoming`` and keep it; refused: nothing kept."""
    try:
        result = run_calibration(manifest)
    except CalibrationError as exc:
        raise InvalidRequest("manifest", str(exc)) from None
    views = json.loads(manifest.read_text())["views"]
    images = [{"image": v["board"], "laser": v.get("laser")} for v in views]
    return store.commit(incoming, result, source=source, images=images)


def make_simulated(store: CalibrationStore, *, rig: str, seed: int, board_views: int,
                   laser_views: int) -> str:
    """Render a calibration set on the simulated rig and calibrate from it; the new id.

    Raises:
        TransitionError: the workstation's rig has no simulated camera (409).
        Unavailable: another calibration is being made (503).
        InvalidRequest: counts the simulator cannot render, or a refused calibration.
    """
    if not rig_kind(rig).simulated_camera:  # only the simulator renders targets
        raise TransitionError(f"rig {rig} has a real camera: the simulator cannot capture "
                              "calibration targets with it; upload images instead")
    with _exclusive(store):
        incoming = store.incoming()
        try:
            try:
                manifest = render_simulated_set(incoming, seed=seed, board_views=board_views,
                                                laser_views=laser_views)
            except ValueError as exc:
                raise InvalidRequest("simulated", str(exc)) from None
            return _calibrate(store, incoming, manifest, "simulated")
        except BaseException:
            store.discard(incoming)
            raise


class _exclusive:
    """Hold the store's one-calibration-at-a-time lock, or refuse (503)."""

    def __init__(self, store: CalibrationStore) -> None:
        self._making = store.making

    def __enter__(self) -> None:
        if not self._making.acquire(blocking=False):
            raise Unavailable(BUSY, retry_after_s=BUSY_RETRY_S)

    def __exit__(self, *_: object) -> None:
        self._making.release()


def _named_images(manifest: bytes) -> list[tuple[str, str]]:
    """(where, name) of every image a manifest's views name, where it can tell."""
    try:
        data = json.loads(manifest)
    except (ValueError, UnicodeDecodeError):
        return []  # read_manifest says why
    views = data.get("views") if isinstance(data, dict) else None
    named = []
    for i, view in enumerate(views if isinstance(views, list) else []):
        for key in IMAGE_KEYS:
            value = view.get(key) if isinstance(view, dict) else None
            if isinstance(value, str):
                named.append((f"views[{i}].{key}", value))
    return named


def _check_names(manifest: bytes, names: list[str]) -> None:
    """Every image the manifest names is uploaded, under a plain name, and no other."""
    for name in names:
        if not IMAGE_NAME_RE.match(name) or name in RESERVED:
            raise InvalidRequest("images", f"{name!r} is not a plain image file name "
                                 "(letters, digits, '.', '_', '-'; no folders)")
    if len(set(names)) != len(names):
        twice = next(n for n in names if names.count(n) > 1)
        raise InvalidRequest("images", f"{twice} is uploaded twice")
    named = _named_images(manifest)
    for where, name in named:
        if name not in names:
            raise InvalidRequest("manifest", f"{where}: {name}: no such file among the "
                                 "uploaded images")
    unused = sorted(set(names) - {n for _, n in named})
    if named and unused:
        raise InvalidRequest("images", f"{unused[0]} is not named by the manifest")


def _copy(source: BinaryIO, target: Path, *, limit: int, what: str) -> None:
    total = 0
    with target.open("wb") as out:
        while chunk := source.read(1024 * 1024):
            total += len(chunk)
            if total > limit:
                raise InvalidRequest(what, f"larger than the {limit} bytes accepted")
            out.write(chunk)


def make_uploaded(store: CalibrationStore, manifest: BinaryIO,
                  images: Iterable[tuple[str, BinaryIO]], *, max_image_bytes: int) -> str:
    """Calibrate from an uploaded manifest and its images; the new id.

    Args:
        store: where the calibration is kept.
        manifest: the manifest JSON.
        images: (file name, data) of each image, named as the manifest names them.
        max_image_bytes: largest image accepted.

    Raises:
        Unavailable: another calibration is being made (503).
        InvalidRequest: a bad manifest or image, a missing or extra file, or a
            refused calibration (the CalibrationError's message).
    """
    with _exclusive(store):
        text = manifest.read(MAX_MANIFEST_BYTES + 1)
        if len(text) > MAX_MANIFEST_BYTES:
            raise InvalidRequest("manifest", f"larger than the {MAX_MANIFEST_BYTES} bytes "
                                 "accepted")
        files = list(images)
        _check_names(text, [name for name, _ in files])
        incoming = store.incoming()
        try:
            (incoming / "manifest.json").write_bytes(text)
            for name, data in files:
                _copy(data, incoming / name, limit=max_image_bytes, what=f"images.{name}")
            return _calibrate(store, incoming, incoming / "manifest.json", "upload")
        except BaseException:
            store.discard(incoming)
            raise


def view_png(store: CalibrationStore, cal_id: str, index: int) -> bytes:
    """PNG of one view: its image (the laser image for a laser view) with the detected
    corners (``cv2.drawChessboardCorners``) and the stripe centres used drawn on it."""
    folder = store.folder(cal_id)
    views = store.read(cal_id, "views.json")["views"]
    if not 0 <= index < len(views):
        raise NotFound(f"calibration {cal_id} has no view {index} (it has {len(views)})")
    view = views[index]
    image = cv2.imread(str(folder / (view["laser"] or view["image"])), cv2.IMREAD_COLOR)
    if image is None:
        raise NotFound(f"calibration {cal_id}: the image of view {index} is unreadable")
    if view["corners_px"] is not None:
        pattern = json.loads((folder / "manifest.json").read_text())["pattern"]
        corners = np.asarray(view["corners_px"], dtype=np.float32).reshape(-1, 1, 2)
        cv2.drawChessboardCorners(image, (pattern["columns"], pattern["rows"]), corners, True)
    for col, row in view["stripe_px"] or []:
        cv2.circle(image, (round(col), round(row)), 1, STRIPE_BGR, -1)
    ok, data = cv2.imencode(".png", image)
    if not ok:
        raise NotFound(f"calibration {cal_id}: view {index} could not be drawn")
    return bytes(data.tobytes())


def summary(store: CalibrationStore, cal_id: str) -> dict[str, Any]:
    """The listing's fields of one calibration."""
    return {**store.listing(cal_id), "active": store.active_id == cal_id}


def detail(store: CalibrationStore, cal_id: str) -> dict[str, Any]:
    """Everything the calibration page shows of one calibration."""
    data = store.read(cal_id)
    views = store.read(cal_id, "views.json")["views"]
    points = store.read(cal_id, "points.json")
    rows = []
    for i, (report, view) in enumerate(zip(data["per_view"], views, strict=True)):
        rows.append({**report, "index": i, "laser": view["laser"],
                     "corners": 0 if view["corners_px"] is None else len(view["corners_px"]),
                     "stripe_points": 0 if view["stripe_px"] is None else len(view["stripe_px"]),
                     "image_url": f"/api/calibrations/{cal_id}/views/{i}.png"})
    return {**summary(store, cal_id), "result": data, "per_view": rows,
            "laser_points_mm": points["points_mm"], "residuals_mm": points["residuals_mm"]}
