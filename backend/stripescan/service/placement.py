"""Where a run request's part sits, and the range it may scan there.

A part sits on the linear stage or on the turntable. The simulator puts it where the
request's ``stage`` says, else where the part's manifest does (a part with a
``[turntable]`` table turns); a rig of fixed motion (the ``simulated_turntable`` kind
always turns; a linear stage never does) leaves no choice. A turntable run is asked in
degrees (``step_deg``, ``start_deg``, ``stop_deg``), a linear one in millimetres; a
request that mixes them, puts a part without a mesh on the turntable, or asks for a
range outside the part or the turn is 422 naming the field.
"""

from __future__ import annotations

from dataclasses import replace

from stripescan.parts.manifest import Part
from stripescan.recording.records import ScanConfig
from stripescan.rigkinds import RigKind, rig_turns
from stripescan.scan.motion import turn_range
from stripescan.service.errors import InvalidRequest

SIMULATED_KINDS = frozenset({RigKind.SIMULATED, RigKind.SIMULATED_TURNTABLE})
LINEAR_FIELDS = ("step_mm", "start_mm", "stop_mm", "speed_mm_s")
TURNTABLE_FIELDS = ("step_deg", "start_deg", "stop_deg")


def turns(part: Part, stage: str | None, rig_turns: bool | None) -> bool:
    """Whether a run of ``part`` asked with ``stage`` turns: the rig's motion when it
    is fixed (``rig_turns`` True or False), else the request's, else the part's.

    Raises:
        InvalidRequest: a stage the rig does not have.
    """
    if rig_turns is not None:
        if stage is not None and (stage == "turntable") != rig_turns:
            have = "a turntable" if rig_turns else "a linear stage"
            raise InvalidRequest("stage", f"this workstation's rig has {have} only, "
                                          f"got {stage!r}")
        return rig_turns
    if stage is not None:
        return stage == "turntable"
    return part.turntable is not None


def check_range(part: Part, start_mm: float | None, stop_mm: float | None) -> None:
    """A linear run's range lies on the part and goes forward.

    Raises:
        InvalidRequest: naming ``start_mm`` or ``stop_mm``.
    """
    start = part.scan_range_mm[0] if start_mm is None else start_mm
    stop = part.scan_range_mm[1] if stop_mm is None else stop_mm
    length = part.size_mm[1]
    for name, value in (("start_mm", start), ("stop_mm", stop)):
        if not 0.0 <= value <= length:
            raise InvalidRequest(
                name, f"must lie on the part ({part.name}: stage mm 0..{length:g}), got "
                f"{value:g}")
    if stop <= start:
        raise InvalidRequest("stop_mm", f"must be greater than start_mm ({start:g}), got {stop:g}")


def check_placement(part: Part, config: ScanConfig, *, kind: str,
                    stage_kind: str = "linear") -> ScanConfig:
    """The request's config with its ``stage`` settled (module doc), for a workstation
    whose rig is of ``kind`` (its GRBL driving ``stage_kind``).

    Raises:
        InvalidRequest: the first field that does not fit where the part sits.
    """
    rotary = turns(part, config.stage, rig_turns(kind, stage_kind))
    wrong = LINEAR_FIELDS if rotary else TURNTABLE_FIELDS
    for name in wrong:
        if getattr(config, name) is not None:
            where = ("on the turntable (it takes step_deg, start_deg, stop_deg)" if rotary
                     else "on the linear stage (it takes step_mm, start_mm, stop_mm)")
            raise InvalidRequest(name, f"{part.name} is scanned {where}")
    if not rotary:
        check_range(part, config.start_mm, config.stop_mm)
        return replace(config, stage="linear")
    if part.mesh_path is None and kind in SIMULATED_KINDS:  # a real object needs none
        raise InvalidRequest("stage", f"{part.name} has no mesh: the simulated turntable "
                                      "turns a mesh part (an STL) only")
    try:
        turn_range(config, part)
    except ValueError as exc:
        field = "step_deg" if "step_deg" in str(exc) else "stop_deg"
        raise InvalidRequest(field, str(exc)) from None
    return replace(config, stage="turntable")
