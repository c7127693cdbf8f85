"""What a live turntable run does differently from a linear one: its surface and its
coverage are those of a turn.

A rotary rig (its calibration's ``motion`` is "rotary": the simulated turntable, a
GRBL turntable) turns the part a step per profile (:func:`stripescan.scan.motion.turn_range`);
the frame pipeline triangulates each frame into the object frame, so the cloud needs no
more work. The surface is the zipper of consecutive angular profiles, the last joined
to the first when the run went all the way round
(:func:`stripescan.geometry.turntable.turn_surface`); coverage is the share of (angle x
height) cells with a point (:func:`~stripescan.geometry.turntable.turn_coverage`).
The profile of a point is its frame's step from the start, not its frame number: an
adaptive run's retakes share their profile's angle.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import replace
from typing import Any

import numpy as np
import numpy.typing as npt

from stripescan.geometry.surface import Surface
from stripescan.geometry.turntable import turn_coverage, turn_surface
from stripescan.parts.manifest import Part, TurntableSpec
from stripescan.parts.meshdistance import MeshDistance
from stripescan.parts.upload import read_stl
from stripescan.recording.records import FrameRecord
from stripescan.scan.motion import Motion

MAX_TRUTH_TRIANGLES = 2_000_000
"""The most triangles of a mesh part read for a turntable run's truth."""

IntArray = npt.NDArray[np.int64]
FloatArray = npt.NDArray[np.float64]


def placed(part: Part, stage: str | None) -> Part:
    """The part where a run's ``stage`` puts it: "linear" takes a turntable part off the
    plate (its top scanned on the stage), "turntable" puts a mesh part on it at the
    default step (:class:`~stripescan.parts.manifest.TurntableSpec`); None leaves it
    where its manifest does. The simulated rig turns the part iff ``part.turntable``."""
    if stage == "linear" and part.turntable is not None:
        return replace(part, turntable=None)
    if stage == "turntable" and part.turntable is None and part.mesh_path is not None:
        return replace(part, turntable=TurntableSpec(
            axis_mm=(0.0, part.size_mm[1] / 2.0)))
    return part


def turn_truth(part: Part) -> Callable[[FloatArray], FloatArray]:
    """The truth of a turntable run of ``part``: the signed normal distance (mm,
    positive outside) of each object-frame point to the part's mesh
    (:class:`~stripescan.parts.meshdistance.MeshDistance`); NaN for every point of a
    part without a mesh (a real object: no truth).

    The object frame is the mesh's, scaled to mm, with the turntable's axis
    (``part.turntable.axis_mm``) at its origin.
    """
    if part.mesh_path is None:
        return lambda p: np.full(len(p), np.nan)
    tri = read_stl(part.mesh_path.read_bytes(), max_triangles=MAX_TRUTH_TRIANGLES)
    tri = np.asarray(tri, dtype=np.float64).reshape(-1, 3, 3) * part.mesh_scale
    axis = part.turntable.axis_mm if part.turntable is not None else (0.0, 0.0)
    tri[..., 0] -= axis[0]
    tri[..., 1] -= axis[1]
    return MeshDistance(tri).signed


def point_profiles(records: list[FrameRecord], frame_of_point: npt.ArrayLike,
                   motion: Motion) -> IntArray:
    """(N,) the profile (angle step from the start, 0 .. profiles_per_turn - 1) of each
    point, from its frame's stage angle."""
    frames = np.asarray(frame_of_point, dtype=np.int64)
    angle = np.array([r.stage_mm for r in records], dtype=np.float64)
    if not frames.size:
        return np.zeros(0, dtype=np.int64)
    steps = np.rint((angle[frames] - motion.start_mm) / motion.step_mm).astype(np.int64)
    return np.mod(steps, motion.profiles_per_turn)


def rotary_surface(points: npt.NDArray[np.float64], props: Mapping[str, Any],
                   records: list[FrameRecord], motion: Motion) -> Surface:
    """The surface of the run's turn: consecutive profiles zipped, closed on a full turn.

    A run short of a full turn is not closed: its profiles are numbered over a turn of
    ``profiles_per_turn`` and the last planned one is not next to the first.
    """
    profiles = point_profiles(records, props["frame"], motion)
    per_turn = motion.profiles_per_turn
    if not motion.full_turn:  # leave the gap between the last profile and the first open
        per_turn += 1
    return turn_surface(points, profiles, np.asarray(props["column"], dtype=np.float64),
                        profiles_per_turn=per_turn)


def closes(surface: Surface, profile_of_point: npt.ArrayLike, per_turn: int) -> bool:
    """Whether the surface joins the turn's last profile to its first."""
    if surface.is_empty:
        return False
    profiles = np.asarray(profile_of_point, dtype=np.int64)[surface.point_index][surface.faces]
    return bool(np.any((profiles.min(axis=1) == 0) & (profiles.max(axis=1) == per_turn - 1)))


def joined_share(surface: Surface, profile_of_point: npt.ArrayLike, per_turn: int) -> float:
    """The share of the turn's neighbouring profile pairs (the last and the first
    included) that a triangle joins, 0 to 1: 1 for a surface closed all round."""
    if surface.is_empty:
        return 0.0
    prof = np.asarray(profile_of_point, dtype=np.int64)[surface.point_index][surface.faces]
    lo, hi = prof.min(axis=1), prof.max(axis=1)
    pair = np.where((lo == 0) & (hi == per_turn - 1), per_turn - 1, lo)
    return float(np.unique(pair).size / per_turn)


def rotary_metrics(points: npt.NDArray[np.float64], props: Mapping[str, Any],
                   records: list[FrameRecord], motion: Motion,
                   surface: Surface | None) -> dict[str, Any]:
    """A turn's own metrics (report.json): the stage unit, the profiles of a turn,
    coverage of the (angle x height) cells, and with a surface whether it closes and
    the share of neighbouring profiles it joins."""
    profiles = point_profiles(records, props["frame"], motion)
    per_turn = motion.profiles_per_turn
    out: dict[str, Any] = {
        "motion": "rotary", "stage_unit": "deg", "profiles_per_turn": per_turn,
        "full_turn": motion.full_turn,
        "coverage": turn_coverage(points, profiles, per_turn) if len(points) else None,
        "holes": None,
    }
    if surface is not None:
        out["closed"] = motion.full_turn and closes(surface, profiles, per_turn)
        out["joined_share"] = joined_share(surface, profiles, per_turn)
    return out
