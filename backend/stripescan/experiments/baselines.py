"""The best single fixed exposure of a part: the oracle a fixed-exposure operator
could at best reach.

A coarse log-spaced sweep of exposures (8 by default) over a few profiles of the
part (5, spread over its scan range like Ta/Tb's), every frame through the same
pipeline as a fixed run. The criterion is the most effective points: the mean
number of points per frame at an exposure (with every frame of a fixed run valid,
that is R_eff times the columns), picked robustly (:func:`most_points_exposure`): on
the counts smoothed over each exposure's neighbours (weights 1/4, 1/2, 1/4 in log
exposure), so a plateau wins over a lone peak a few profiles' noise made (picked raw,
best_fixed flipped between 2.9 and 4.7 ms across seeds, issue 23), over 9 profiles;
ties go to the shorter exposure. The exposure
with the lowest truth RMSE (normal distance, :mod:`stripescan.scan.metrics`) over
the same frames is reported beside it, and the *oracle* (``oracle_ms``,
:func:`oracle_exposure`): the lowest truth RMSE among the exposures that give at least
half the most points per frame (a dark exposure that measures a few easy columns
well is no scan), the ceiling of fixed exposure where the truth is known. The sweep's frames and rig time are its
own cost, reported apart: it is an oracle, not part of a run.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stripescan.control import ControlConfig, make_controller
from stripescan.devices.factory import RigFactory, simulated_rig
from stripescan.devices.protocols import Rig, scan_speed_mm_s
from stripescan.parts import Part, load_part
from stripescan.scan.metrics import scan_time_s, truth_normal_errors
from stripescan.scan.motion import profile_positions
from stripescan.scan.pipeline import PipelineConfig, initial_state, process_frame
from stripescan.scan.rotary import turn_truth
from stripescan.stripe import BpnnModel

SWEEP_EXPOSURES = 8
SWEEP_PROFILES = 9


@dataclass(frozen=True)
class FixedSweep:
    """What a fixed-exposure sweep measured.

    Attributes:
        exposures_ms: (E,) the exposures swept, shortest first, ms.
        stages_mm: (S,) the profiles, stage positions, mm.
        points_per_frame: (E,) mean points per frame at each exposure.
        truth_rmse_mm: (E,) RMSE of the normal distances of those points, mm
            (None where there were none).
        best_points_ms: the exposure with the most points per frame, ms.
        best_rmse_ms: the exposure with the lowest truth RMSE, ms (None: no points).
        frames: frames the sweep took (E * S).
        time_s: their time on the rig's clock, s.
        oracle_ms: the fixed oracle's exposure (:func:`oracle_exposure`), ms.
    """

    exposures_ms: tuple[float, ...]
    stages_mm: tuple[float, ...]
    points_per_frame: tuple[float, ...]
    truth_rmse_mm: tuple[float | None, ...]
    best_points_ms: float
    best_rmse_ms: float | None
    frames: int
    time_s: float
    oracle_ms: float | None = None

    def to_dict(self) -> dict[str, object]:
        """A JSON-ready copy (compare.json's ``best_fixed_sweep``)."""
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.__dict__.items()}


def log_exposures_ms(lo_ms: float, hi_ms: float, count: int = SWEEP_EXPOSURES) -> tuple[float, ...]:
    """``count`` exposures log-spaced from ``lo_ms`` to ``hi_ms`` inclusive, ms.

    Raises:
        ValueError: not 0 < lo_ms <= hi_ms, or count below 2.
    """
    if not 0 < lo_ms <= hi_ms or count < 2:
        raise ValueError(f"need 0 < lo <= hi and count >= 2, got {lo_ms}, {hi_ms}, {count}")
    return tuple(float(t) for t in np.geomspace(lo_ms, hi_ms, count))


def sweep_profiles_mm(part: Part, count: int = SWEEP_PROFILES) -> tuple[float, ...]:
    """``count`` stage positions spread over 5..95 % of the part's scan range, mm."""
    return profile_positions(part, count)


def fixed_sweep(rig: Rig, part: Part, exposures_ms: tuple[float, ...],
                stages_mm: tuple[float, ...], *, pipeline: PipelineConfig | None = None,
                ) -> FixedSweep:
    """Every exposure on every profile, as a fixed run processes frames (module doc)."""
    cc = ControlConfig(exposure_limits_ms=rig.camera.exposure_limits_ms)
    config = pipeline or PipelineConfig(mode="fixed", control=cc, smooth_every=0)
    ctrl = make_controller("linear", config.control)
    counts = np.zeros((len(exposures_ms), len(stages_mm)))
    errors: list[list[np.ndarray]] = [[] for _ in exposures_ms]
    # a turn's points are judged against the mesh, a linear scan's against the height field
    truth = (turn_truth(part) if rig.calibration.motion == "rotary"
             else lambda p: truth_normal_errors(p, part))
    taken: list[tuple[float, float]] = []
    for j, stage in enumerate(stages_mm):
        for i, t in enumerate(exposures_ms):
            frame = rig.capture(t, stage)
            taken.append((frame.exposure_ms, frame.stage_mm))
            outcome, _ = process_frame(frame, initial_state(ctrl, t), controller=ctrl,
                                       calibration=rig.calibration, config=config)
            counts[i, j] = outcome.points.shape[0]
            errors[i].append(truth(outcome.points))
    per_frame = counts.mean(axis=1)
    rmse = [_rmse(np.concatenate(e)) for e in errors]
    finite = [(r, t) for r, t in zip(rmse, exposures_ms, strict=True) if r is not None]
    stage = scan_speed_mm_s(rig.stage)
    return FixedSweep(
        exposures_ms=tuple(exposures_ms), stages_mm=tuple(stages_mm),
        points_per_frame=tuple(float(v) for v in per_frame), truth_rmse_mm=tuple(rmse),
        best_points_ms=most_points_exposure(tuple(exposures_ms), tuple(per_frame)),
        best_rmse_ms=min(finite)[1] if finite else None, frames=len(taken),
        oracle_ms=oracle_exposure(tuple(exposures_ms), tuple(float(v) for v in per_frame),
                                  tuple(rmse)),
        time_s=scan_time_s([e for e, _ in taken], [y for _, y in taken],
                           frame_rate_hz=rig.camera.frame_rate_hz, stage_speed_mm_s=stage))


def most_points_exposure(exposures_ms: tuple[float, ...],
                         points_per_frame: tuple[float, ...]) -> float:
    """The exposure with the most points per frame after smoothing the counts over
    each exposure's neighbours (1/4, 1/2, 1/4; the ends repeated), ms (module doc)."""
    n = np.asarray(points_per_frame, dtype=np.float64)
    padded = np.concatenate([n[:1], n, n[-1:]])
    smooth = 0.25 * padded[:-2] + 0.5 * padded[1:-1] + 0.25 * padded[2:]
    return float(exposures_ms[int(np.argmax(smooth))])


ORACLE_MIN_POINTS = 0.5
"""The oracle's exposures give at least this share of the sweep's most points per frame."""


def oracle_exposure(exposures_ms: tuple[float, ...], points_per_frame: tuple[float, ...],
                    truth_rmse_mm: tuple[float | None, ...]) -> float | None:
    """The exposure of lowest truth RMSE among those with at least
    :data:`ORACLE_MIN_POINTS` of the most points per frame, ms (None: no truth)."""
    most = max(points_per_frame, default=0.0)
    fit = [(r, t) for t, n, r in zip(exposures_ms, points_per_frame, truth_rmse_mm, strict=True)
           if r is not None and n >= ORACLE_MIN_POINTS * most and n > 0]
    return min(fit)[1] if fit else None


def _rmse(d: np.ndarray) -> float | None:
    d = d[np.isfinite(d)]
    return float(np.sqrt(np.mean(d**2))) if d.size else None


def find_best_fixed(part_name: str | Part, *, seed: int = 0,
                    exposures_ms: tuple[float, ...] | None = None,
                    profiles: int = SWEEP_PROFILES, rig_factory: RigFactory | None = None,
                    model: BpnnModel | None = None) -> FixedSweep:
    """The fixed sweep of a part on a rig of ``rig_factory`` (module doc).

    Args:
        part_name: a part's name or manifest path, or the loaded part.
        seed: the rig's noise seed.
        exposures_ms: the exposures to sweep (None: 8 log-spaced over the camera's
            limits).
        profiles: how many profiles.
        rig_factory: makes the rig (the simulator by default).
        model: the BPNN (None: the shipped one).
    """
    part = part_name if isinstance(part_name, Part) else load_part(part_name)
    with (rig_factory or simulated_rig)(part, seed, None) as rig:
        limits = rig.camera.exposure_limits_ms
        exposures = exposures_ms or log_exposures_ms(*limits)
        cc = ControlConfig(exposure_limits_ms=limits)
        pipeline = PipelineConfig(mode="fixed", control=cc, smooth_every=0, model=model)
        stages = profile_positions(part, profiles, rotary=rig.calibration.motion == "rotary")
        return fixed_sweep(rig, part, exposures, stages, pipeline=pipeline)
