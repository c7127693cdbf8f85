"""The rig factory: the one place where a device class is chosen.

Everything above ``hardware/`` gets its rig from a :data:`RigFactory`, chosen once
from the workstation's settings (``Settings.rig``) or the command line, and never
names a device class itself. A real sensor plugs in here.
"""

from __future__ import annotations

from collections.abc import Callable

from stripescan.hardware.devices import Rig
from stripescan.hardware.rig import Faults, SimulatedRig
from stripescan.parts.manifest import Part

RigFactory = Callable[[Part, int, Faults | None], Rig]
"""``factory(part, seed, faults) -> Rig``: the sensor and stage for a run on ``part``
(``seed``: noise seed of a simulated rig; ``faults``: fault injection, simulator only)."""

RIG_KINDS = ("simulated",)
"""The rigs this workstation can drive."""


def simulated_rig(part: Part, seed: int = 0, faults: Faults | None = None) -> Rig:
    """The physical simulator of the sensor with the part on its stage."""
    return SimulatedRig(part, seed=seed, faults=faults)


def rig_factory(kind: str = "simulated") -> RigFactory:
    """The factory of a rig kind (one of :data:`RIG_KINDS`).

    Raises:
        ValueError: an unknown kind.
    """
    if kind == "simulated":
        return simulated_rig
    raise ValueError(f"unknown rig {kind!r} (known: {', '.join(RIG_KINDS)})")
