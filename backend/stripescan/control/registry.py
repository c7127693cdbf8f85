"""The exposure controllers by name: what a run's ``controller`` setting picks."""

from __future__ import annotations

from collections.abc import Callable

from stripescan.control.clipshare import ClipShareController
from stripescan.control.controllers import (
    ControlConfig,
    Controller,
    ControllerName,
    LinearIteration,
    SecantController,
)
from stripescan.control.intensity import IntensityController
from stripescan.control.wellexposed import WellExposedController

CONTROLLERS: dict[str, Callable[[ControlConfig], Controller]] = {
    "linear": LinearIteration,
    "secant": SecantController,
    "intensity": IntensityController,
    "clip_share": ClipShareController,
    "well_exposed": WellExposedController,
}
"""Controllers by name; "linear" (the paper's eq. 13) is the default."""

ASW_CONTROLLERS: tuple[ControllerName, ...] = ("linear", "secant")
"""The controllers that steer the ASW into the band (the rest are baselines)."""

DEFAULT_CONTROLLER: ControllerName = "linear"


def make_controller(name: str = DEFAULT_CONTROLLER, config: ControlConfig | None = None) -> Controller:
    """A controller by its registry name (a ``ControllerName``), with ``config``.

    Raises:
        ValueError: the name is not in ``CONTROLLERS``.
    """
    try:
        factory = CONTROLLERS[name]
    except KeyError:
        raise ValueError(
            f"unknown controller {name!r}; choose one of {', '.join(sorted(CONTROLLERS))}"
        ) from None
    return factory(config if config is not None else ControlConfig())
