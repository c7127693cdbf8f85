"""Exposure control (paper sec. 5): pure controller steps over frozen state."""

from stripescan.control.clipshare import ClipShareController, clip_statistics
from stripescan.control.controllers import (
    DEFAULT_BAND_PX,
    DEFAULT_TARGET_PX,
    Action,
    ControlConfig,
    Controller,
    ControllerName,
    ControlState,
    FrameKind,
    LinearIteration,
    Measurement,
    SecantController,
    clamp_exposure,
    classify,
    in_band,
    start_state,
)
from stripescan.control.intensity import IntensityController, peak_statistics
from stripescan.control.plants import (
    AffinePlant,
    DriftingPlant,
    NoisyPlant,
    Plant,
    PowerPlant,
    Trace,
    measure,
    simulate,
)
from stripescan.control.registry import (
    ASW_CONTROLLERS,
    CONTROLLERS,
    DEFAULT_CONTROLLER,
    make_controller,
)
from stripescan.control.wellexposed import (
    WellExposedController,
    predicted_information,
    predicted_levels,
)

__all__ = [
    "ASW_CONTROLLERS",
    "CONTROLLERS",
    "DEFAULT_BAND_PX",
    "DEFAULT_CONTROLLER",
    "DEFAULT_TARGET_PX",
    "Action",
    "AffinePlant",
    "ControlConfig",
    "ControlState",
    "Controller",
    "ControllerName",
    "DriftingPlant",
    "FrameKind",
    "IntensityController",
    "ClipShareController",
    "clip_statistics",
    "LinearIteration",
    "Measurement",
    "NoisyPlant",
    "Plant",
    "PowerPlant",
    "SecantController",
    "Trace",
    "clamp_exposure",
    "classify",
    "in_band",
    "make_controller",
    "measure",
    "peak_statistics",
    "simulate",
    "start_state",
    "WellExposedController",
    "predicted_information",
    "predicted_levels",
]
