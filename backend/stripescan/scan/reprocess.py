"""Reprocess a recorded run: its kept frames, in recorded order, through the frame
pipeline again with other processing settings (ASW method, centre method).

The frames come from the run folder (:class:`~stripescan.recording.replay.ReplayRig`),
each as it was taken, with its recorded exposure: the controller runs, but does not
choose the frames. So the same settings reproduce the run's records and cloud.ply
point for point, and other settings change only what they change: with another
ASW method the frames' widths, hence (adaptive runs) which frames are effective;
with another centre method the sub-pixel rows, hence the points of the same
frames. The new run's report.json names its source and settings and says how its
cloud differs from the source's (:func:`cloud_differences`).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from stripescan.geometry.ply import read_ply_points
from stripescan.parts import Part, load_part
from stripescan.recording.outputs import write_outputs
from stripescan.recording.records import (
    AswMethod,
    ScanConfig,
    ScanResult,
    read_frames_csv,
    scan_config_from_dict,
)
from stripescan.recording.replay import ReplayError, ReplayRig
from stripescan.scan.engine import FrameCallback, replay_scan
from stripescan.stripe import CenterMethod

__all__ = ["ReplayError", "cloud_differences", "default_out_dir", "reprocess_run",
           "source_config"]


def default_out_dir(run_dir: Path, asw_method: str, centres: str) -> Path:
    """Where ``stripescan reprocess`` writes by default: inside the source run's folder,
    ``RUN_DIR/reprocessed-<asw>-<centres>/`` (it goes with its frames)."""
    return run_dir / f"reprocessed-{asw_method}-{centres}"


def source_config(run_dir: Path) -> ScanConfig:
    """The settings of a recorded run (its report.json's ``config``).

    Raises:
        ReplayError: not a run folder (no readable report.json with a config).
    """
    path = run_dir / "report.json"
    try:
        data = json.loads(path.read_text())
        return scan_config_from_dict(data["config"])
    except FileNotFoundError:
        raise ReplayError(f"{run_dir}: not a run folder (no report.json)") from None
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ReplayError(f"{path}: not a run report ({type(exc).__name__}: {exc})") from None


def reprocess_run(run_dir: Path, *, asw_method: AswMethod | None = None,
                  centres: CenterMethod | None = None, out_dir: Path | None = None,
                  part: Part | None = None, label: str | None = None,
                  model: Any = None, on_frame: FrameCallback | None = None,
                  should_abort: Callable[[], bool] | None = None) -> ScanResult:
    """Replay a recorded run's frames through the pipeline with other settings.

    Args:
        run_dir: the recorded run's folder (it kept its frames).
        asw_method, centres: the new settings (None: the source run's).
        out_dir: where the new run's files go (None: nowhere); never ``run_dir``.
        part: the part, already loaded (None: the source config's).
        label: the new run's label (None: the source's).
        model: the BPNN (None: the shipped weights).
        on_frame, should_abort: as for :func:`stripescan.scan.run_scan`.

    Returns:
        The new run; ``metrics["reprocess"]`` names the source, both settings and
        the differences (:func:`cloud_differences`), ``metrics["replay"]`` the rig's
        replay log.

    Raises:
        ReplayError: not a run folder, no frames kept, no calibration, or
            ``out_dir`` is the run folder itself.
        stripescan.parts.PartError: the source's part cannot be loaded.
    """
    run_dir = Path(run_dir)
    if out_dir is not None and out_dir.resolve() == run_dir.resolve():
        raise ReplayError(f"{out_dir}: the output must not be the recorded run's own folder")
    source = source_config(run_dir)
    rig = ReplayRig(run_dir)
    part = part if part is not None else load_part(source.part)
    config = replace(source, asw_method=asw_method or source.asw_method,
                     centres=centres or source.centres, keep_frames=False,
                     label=source.label if label is None else label)
    result = replay_scan(config, rig.recorded(), rig=rig, part=part, model=model,
                         on_frame=on_frame, should_abort=should_abort, out_dir=out_dir)
    result.metrics["reprocess"] = {
        "source": str(run_dir),
        "source_settings": {"asw_method": source.asw_method, "centres": source.centres},
        "settings": {"asw_method": config.asw_method, "centres": config.centres},
        "frames_replayed": len(result.records),
        "differences": cloud_differences(run_dir, result),
    }
    if out_dir is not None:
        write_outputs(result, out_dir, points=False, mesh=False, frames=False)
    return result


def cloud_differences(run_dir: Path, result: ScanResult) -> dict[str, Any]:
    """How a reprocessed run differs from its source, frame by frame and point by point.

    Frames: how many changed their validity (effective-frame decision) and the mean
    |ASW change| over frames measured in both. Points: counts, whether the clouds
    are identical (same points, same order, same frames), and over the frames with
    points in both the points matched by x (nearest within half the source's point
    spacing in that frame) with their mean and largest |dz|, mm.
    """
    before = {r["index"]: r for r in read_frames_csv((run_dir / "frames.csv").read_bytes())}
    after = {r.index: r for r in result.records}
    common = sorted(set(before) & set(after))
    flips = [i for i in common if bool(before[i]["valid"]) != after[i].valid]
    asw = [abs(after[i].asw_px - before[i]["asw_px"]) for i in common  # type: ignore[operator]
           if after[i].asw_px is not None and before[i]["asw_px"] is not None]
    points, props = read_ply_points(run_dir / "cloud.ply")
    frame_a = np.asarray(props.get("frame", np.zeros(0)), dtype=np.int64)
    frame_b = np.asarray(result.point_props["frame"], dtype=np.int64)
    identical = (points.shape == result.points.shape and np.array_equal(points, result.points)
                 and np.array_equal(frame_a, frame_b))
    dz = _matched_dz(points, frame_a, result.points, frame_b)
    return {
        "frames_compared": len(common),
        "valid_changed": len(flips),
        "valid_changed_frames": flips[:100],
        "mean_abs_asw_diff_px": float(np.mean(asw)) if asw else None,
        "points_source": int(points.shape[0]),
        "points": int(result.points.shape[0]),
        "identical": bool(identical),
        "matched_points": int(dz.size),
        "mean_abs_dz_mm": float(np.mean(np.abs(dz))) if dz.size else None,
        "max_abs_dz_mm": float(np.max(np.abs(dz))) if dz.size else None,
    }


def _matched_dz(a: npt.NDArray[np.float64], frame_a: npt.NDArray[np.int64],
                b: npt.NDArray[np.float64], frame_b: npt.NDArray[np.int64],
                ) -> npt.NDArray[np.float64]:
    """(M,) z of b minus z of its match in a, over the frames in both (matched by x:
    nearest, within half of a's median x spacing in that frame)."""
    out: list[npt.NDArray[np.float64]] = []
    for f in np.intersect1d(frame_a, frame_b):
        pa, pb = a[frame_a == f], b[frame_b == f]
        order = np.argsort(pa[:, 0], kind="stable")
        xa = pa[order, 0]
        gaps = np.diff(xa)
        tol = 0.5 * float(np.median(gaps)) if gaps.size else np.inf
        j = np.clip(np.searchsorted(xa, pb[:, 0]), 1, max(len(xa) - 1, 1))
        left = np.abs(pb[:, 0] - xa[j - 1])
        right = np.abs(pb[:, 0] - xa[np.minimum(j, len(xa) - 1)])
        nearest = np.where(left <= right, j - 1, np.minimum(j, len(xa) - 1))
        keep = np.minimum(left, right) <= tol
        out.append(pb[keep, 2] - pa[order][nearest[keep], 2])
    return np.concatenate(out) if out else np.zeros(0)
