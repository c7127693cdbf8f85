"""The picture of a run's last frame, kept in its folder when the run ends (issue 15).

The stripe image stays drawn after a run, and "view" on an old run shows its last
frame: the publisher keeps the live run's last frame; when the run leaves the rig,
:func:`save_last_preview` writes it, shrunk as the live preview is, to ``preview.png``
(lossless, ~10-60 kB) and its frame index, size, centres and live profile (issue 24:
the Scan view's live profile after a reload) to ``preview.json``.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import cv2
import numpy as np

from stripescan import atomic
from stripescan.scan import FrameEvent
from stripescan.scan.profile import frame_profile
from stripescan.schemas.profiler import LiveProfile
from stripescan.schemas.runs import PREVIEW_FILE, PREVIEW_META_FILE
from stripescan.service.errors import NotFound
from stripescan.service.messages import PreviewMessage
from stripescan.service.preview import encode_preview
from stripescan.store import FINAL, Store, is_run_id
from stripescan.stripe import BpnnModel

log = logging.getLogger(__name__)


def save_last_preview(event: FrameEvent, run_dir: Path) -> bool:
    """Write the frame's picture and its meta into the run's folder (atomically); False
    (logged) when it could not be written: a run never fails for its picture."""
    try:
        # The live preview's size and centres (its JPEG is not kept: PNG is lossless).
        width, height, centers, _ = encode_preview(event.image, event.center_cols,
                                                   event.center_rows)
        image = cv2.resize(event.image, (width, height), interpolation=cv2.INTER_AREA)
        ok, png = cv2.imencode(".png", image)
        if not ok:
            raise RuntimeError("PNG encoding failed")
        meta = PreviewMessage(index=event.record.index, width=width, height=height,
                              centers=centers, profile=last_profile(event))
        write_preview(run_dir, meta, png.tobytes())
        return True
    except (OSError, RuntimeError, ValueError, cv2.error):
        log.exception("no picture of the last frame in %s", run_dir)
        return False


def write_preview(run_dir: Path, meta: PreviewMessage, png: bytes) -> None:
    """``preview.png`` and ``preview.json`` into ``run_dir``, each atomically (a reader
    never sees half a picture)."""
    run_dir.mkdir(parents=True, exist_ok=True)
    atomic.write_bytes(run_dir / PREVIEW_FILE, png)
    atomic.write_bytes(run_dir / PREVIEW_META_FILE, json.dumps(meta.model_dump()).encode())


def last_profile(event: FrameEvent, model: BpnnModel | None = None) -> LiveProfile | None:
    """The frame's live profile as the preview message carries it (``model``: the BPNN
    for a frame that gave no points; None: the shipped one); None, logged, when it
    cannot be made."""
    try:
        p = frame_profile(event, calibration=event.calibration, model=model)
    except (ValueError, FloatingPointError):
        log.exception("no live profile of frame %d", event.record.index)
        return None
    return LiveProfile(index=p.index, x_mm=np.round(p.x_mm, 4).tolist(),
                       z_mm=np.round(p.z_mm, 4).tolist(),
                       y_mm=round(float(p.y_mm.mean()), 4) if p.y_mm.size else None,
                       columns=p.columns.tolist(), valid=p.valid.tolist(),
                       image_columns=p.image_columns)


def stored_preview(store: Store, run_id: str, name: str) -> Path:
    """The path of a run's ``preview.png`` or ``preview.json``.

    Raises:
        NotFound: no such run, or it has no picture (it took no frame, ended before this
            workstation kept pictures, or the picture was deleted).
    """
    row = store.get(run_id) if is_run_id(run_id) else None
    if row is None:
        raise NotFound(f"scan {run_id!r} not found")
    path = store.run_dir(run_id) / name
    if not path.is_file():
        if row.status not in FINAL:
            raise NotFound(f"scan {run_id} is {row.status.value}: the picture of its last "
                           "frame is kept when it ends")
        raise NotFound(f"scan {run_id} has no picture of its last frame (it took no frame, "
                       "or it ended before pictures were kept)")
    return path
