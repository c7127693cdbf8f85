"""The names of the rig kinds and what each needs: the one list ``Settings.rig``,
``--rig``, ``/api/config`` and the rig factory's registry
(:mod:`stripescan.devices.factory`, which holds each kind's builder) share.

A module of its own, importing nothing, so the settings can validate a kind without
loading the devices.
"""

from __future__ import annotations

from enum import StrEnum
from pathlib import Path


class RigKind(StrEnum):
    """The rigs a workstation can be set up with (docs/hardware.md).

    - ``simulated``: the physical simulator of camera, laser and stage: a turntable
      for a part with a ``[turntable]`` table, the linear stage otherwise.
    - ``simulated_turntable``: the simulator with a turntable, for any mesh part.
    - ``grbl_simulated``: a GRBL stage carries the (simulated) part; the simulator
      renders each frame at the position the stage confirmed.
    - ``v4l2_grbl``: a V4L2 camera and a GRBL stage, with a measured calibration.
    - ``replay``: a recorded run folder (kept frames) played back.
    - ``genicam_grbl``: a GenICam camera (Aravis) and a GRBL stage, with a measured
      calibration.
    - ``genicam_simulated_stage``: a GenICam camera on a simulated stage that moves
      instantly (trying a camera out: the calibration file's, or a nominal one).
    """

    SIMULATED = "simulated"
    GRBL_SIMULATED = "grbl_simulated"
    V4L2_GRBL = "v4l2_grbl"
    REPLAY = "replay"
    GENICAM_GRBL = "genicam_grbl"
    GENICAM_SIMULATED_STAGE = "genicam_simulated_stage"
    SIMULATED_TURNTABLE = "simulated_turntable"


TURNTABLE_KINDS = frozenset({RigKind.V4L2_GRBL, RigKind.GENICAM_GRBL})
"""Kinds whose GRBL controller may drive a turntable instead of the stage
(``Settings.stage_kind``)."""


def rig_turns(kind: str, stage_kind: str = "linear") -> bool | None:
    """Whether a workstation's rig turns the part: True (a turntable rig), False (a
    linear stage), or None (the simulator and a replay: the part's placement decides)."""
    if kind == RigKind.SIMULATED_TURNTABLE:
        return True
    if kind in (RigKind.SIMULATED, RigKind.REPLAY):
        return None
    return kind in TURNTABLE_KINDS and stage_kind == "turntable"


NEEDS_CALIBRATION = ("rig {kind} needs a calibration file: set calibration_path "
                     "(STRIPESCAN_CALIBRATION_PATH) to a calibration.json")
NEEDS_RECORDING = ("rig replay needs a recorded run: set replay_dir "
                   "(STRIPESCAN_REPLAY_DIR) to a run folder that kept its frames")


def check_needs(kind: str, *, calibration_path: Path | None, replay_dir: Path | None) -> None:
    """Refuse device settings a kind cannot start without (ValueError, one line): the
    one check, made by the settings at start-up and by the factory's builders."""
    if kind in (RigKind.V4L2_GRBL, RigKind.GENICAM_GRBL) and calibration_path is None:
        raise ValueError(NEEDS_CALIBRATION.format(kind=kind))
    if kind == RigKind.REPLAY and replay_dir is None:
        raise ValueError(NEEDS_RECORDING)
