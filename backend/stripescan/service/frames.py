"""A run's kept frames as pictures (the stripe preview's slider over them).

A run that kept its frames (``keep_frames``, every import) has them in
``frames/``: :func:`kept_frames` lists them, :func:`frame_picture` gives one shrunk as
the live preview is (:func:`stripescan.service.preview.encode_preview`), lossless PNG,
with the centres the run's own settings (centre method, theta_w) find on it now.
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2

from stripescan.recording.records import scan_config_from_dict
from stripescan.recording.replay import (
    FRAMES_DIR,
    RecordedFrame,
    ReplayError,
    read_frame_image,
    read_index,
)
from stripescan.schemas.frames import KeptFramePublic, KeptFramesPublic
from stripescan.service.errors import NotFound
from stripescan.service.last_preview import write_preview
from stripescan.service.messages import PreviewMessage
from stripescan.service.preview import encode_preview
from stripescan.store import Store
from stripescan.stripe import THETA_W_PX, BpnnModel, CenterMethod, extract_centers


def _frames_of(store: Store, run_id: str) -> list[RecordedFrame]:
    row = store.get(run_id)
    if row is None:
        raise NotFound(f"scan {run_id!r} not found")
    try:
        return read_index(store.run_dir(run_id))
    except ReplayError:
        raise NotFound(f"scan {run_id} kept no frames (scan with keep_frames, or import a "
                       "recording)") from None


def kept_frames(store: Store, run_id: str) -> KeptFramesPublic:
    """The run's kept frames (404: unknown run, or none kept)."""
    frames = _frames_of(store, run_id)
    row = store.get(run_id)
    unit = "deg" if row is not None and row.config.get("motion") == "rotary" else "mm"
    data = [KeptFramePublic(index=f.index, stage=f.stage_mm, exposure_ms=f.exposure_ms,
                            effective_columns=f.effective_columns) for f in frames]
    return KeptFramesPublic(data=data, count=len(data), stage_unit=unit)


def frame_picture(store: Store, run_id: str, index: int, *,
                  model: BpnnModel | None) -> tuple[PreviewMessage, bytes]:
    """One kept frame: its meta (size, centres in the picture's pixels) and PNG bytes.

    Raises:
        NotFound: unknown run, no frames kept, no frame ``index``, or its file is gone.
    """
    frames = {f.index: f for f in _frames_of(store, run_id)}
    frame = frames.get(index)
    if frame is None:
        raise NotFound(f"scan {run_id} has no kept frame {index} (it kept {len(frames)})")
    row = store.get(run_id)
    centres = scan_config_from_dict(row.config).centres if row is not None else "gravity"
    try:
        return picture(store.run_dir(run_id), frame, centres=centres, model=model)
    except ReplayError:
        raise NotFound(f"scan {run_id}: kept frame {index} is missing or unreadable") from None


def picture(run_dir: Path, frame: RecordedFrame, *, centres: CenterMethod,
            model: BpnnModel | None) -> tuple[PreviewMessage, bytes]:
    """A kept frame of ``run_dir`` shrunk as the live preview, with its centres.

    Raises:
        ReplayError: its file is missing or unreadable.
    """
    image = read_frame_image(run_dir / FRAMES_DIR / frame.file)
    found = extract_centers(image, method=centres, theta_w=_theta_w(run_dir / "report.json"),
                            model=model)
    width, height, points, _ = encode_preview(image, found.columns, found.rows)
    small = cv2.resize(image, (width, height), interpolation=cv2.INTER_AREA)
    ok, png = cv2.imencode(".png", small)
    if not ok:
        raise RuntimeError("PNG encoding failed")
    return PreviewMessage(index=frame.index, width=width, height=height,
                          centers=points), png.tobytes()


def save_last_frame(run_dir: Path, *, centres: CenterMethod, model: BpnnModel | None) -> None:
    """preview.png and preview.json of a run folder's last kept frame (what History's
    "view" shows first, as for a scanned run)."""
    frames = read_index(run_dir)
    if not frames:
        return
    meta, png = picture(run_dir, frames[-1], centres=centres, model=model)
    write_preview(run_dir, meta, png)


def _theta_w(report_path: Path) -> float:
    """The run's theta_w: a turn's own (report.json ``turntable.theta_w_px``), else the
    default."""
    try:
        value = json.loads(report_path.read_text())["turntable"]["theta_w_px"]
        return float(value)
    except (OSError, ValueError, KeyError, TypeError):
        return THETA_W_PX
