"""Devices with a lifecycle: the protocols every rig and its parts follow
(``protocols.py``), the real drivers (a GRBL stage over a serial port, a V4L2
camera), :class:`DeviceRig` (a camera and a stage as one rig), and the rig factory
with its registry of kinds (``factory.py``), the one place a device class is chosen."""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from stripescan.devices.protocols import (
    Camera,
    DeviceError,
    Faults,
    Frame,
    FrameTruth,
    Rig,
    RigDescription,
    RigLifecycle,
    Stage,
    TruthSource,
)
from stripescan.rigkinds import RigKind

if TYPE_CHECKING:
    from stripescan.devices.devicerig import (
        DeviceRig,
        FrameSource,
        Laser,
    )
    from stripescan.devices.factory import (
        SIMULATED_CALIBRATION,
        SIMULATED_EXPOSURE_LIMITS_MS,
        CalibratedRig,
        DeviceConfig,
        RigFactory,
        RigKindSpec,
        calibrated,
        device_config,
        register_rig_kind,
        rig_factory,
        rig_kind,
        rig_kinds,
        simulated_rig,
        unregister_rig_kind,
        with_calibration,
    )

_LAZY = {
    "DeviceRig": "devicerig",
    "FrameSource": "devicerig",
    "Laser": "devicerig",
    "SIMULATED_CALIBRATION": "factory",
    "SIMULATED_EXPOSURE_LIMITS_MS": "factory",
    "CalibratedRig": "factory",
    "DeviceConfig": "factory",
    "RigFactory": "factory",
    "RigKindSpec": "factory",
    "calibrated": "factory",
    "device_config": "factory",
    "register_rig_kind": "factory",
    "rig_factory": "factory",
    "rig_kind": "factory",
    "rig_kinds": "factory",
    "simulated_rig": "factory",
    "unregister_rig_kind": "factory",
    "with_calibration": "factory",
}
"""Names of the modules that build rigs, imported when first asked for: the simulator
and the recordings import ``devices.protocols``, which runs this file first, and the
factory imports them back."""


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'stripescan.devices' has no attribute {name!r}")
    return getattr(importlib.import_module(f"stripescan.devices.{module}"), name)


__all__ = [
    "SIMULATED_CALIBRATION",
    "SIMULATED_EXPOSURE_LIMITS_MS",
    "CalibratedRig",
    "Camera",
    "DeviceConfig",
    "DeviceError",
    "DeviceRig",
    "Faults",
    "Frame",
    "FrameSource",
    "FrameTruth",
    "Laser",
    "Rig",
    "RigDescription",
    "RigFactory",
    "RigKind",
    "RigKindSpec",
    "RigLifecycle",
    "Stage",
    "TruthSource",
    "calibrated",
    "device_config",
    "register_rig_kind",
    "rig_factory",
    "rig_kind",
    "rig_kinds",
    "simulated_rig",
    "unregister_rig_kind",
    "with_calibration",
]
