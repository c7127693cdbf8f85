"""Sub-commands of the ``stripescan`` CLI: one module each, see ``stripescan.cli``."""

from __future__ import annotations

import importlib
import json
import sys
from pathlib import Path
from typing import Any


class UsageError(Exception):
    """Bad input on the command line: exit code 2 and one line on stderr."""


def load_settings(given: dict[str, Any]) -> Any:
    """The workstation's :class:`~stripescan.settings.Settings` from the command line's
    ``given`` values over the environment; a bad value is a :class:`UsageError` naming
    the setting ("data_dir: ...")."""
    from pydantic import ValidationError

    from stripescan.settings import Settings

    try:
        return Settings(**given)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first.get("loc", ()))
        msg = str(first.get("msg", "invalid")).removeprefix("Value error, ")
        raise UsageError(f"{where}: {msg}" if where else msg) from None


def require_extra(module: str, extra: str, *, what: str, hint: str = "") -> None:
    """Raise :class:`UsageError` naming the extra to install when ``module`` (an
    optional dependency) cannot be imported.

    Args:
        module: the module the command needs (``torch``).
        extra: the package's extra that brings it (``train``).
        what: what needs it, for the message (``training``).
        hint: what else would do, appended to the message (``or --no-plots``).
    """
    try:
        importlib.import_module(module)
    except ImportError:
        raise UsageError(f"{what} needs {module}, which is not installed: "
                         f"pip install 'stripescan[{extra}]'{hint}") from None


def emit(args: Any, payload: Any, text: str) -> None:
    """Print ``payload`` as JSON when ``--json`` was given, else ``text``."""
    if getattr(args, "json", False):
        json.dump(payload, sys.stdout, indent=2, default=_default)
        sys.stdout.write("\n")
    else:
        print(text)


def _default(obj: Any) -> Any:
    import numpy as np

    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def add_rig_option(p: Any, *, calibration: bool = True) -> None:
    """``--rig``: which sensor and stage a command drives (the simulator by default), and
    ``--calibration`` (unless ``calibration`` is False): the calibration it triangulates with."""
    from stripescan.rigkinds import RigKind

    p.add_argument("--rig", choices=[k.value for k in RigKind], default=RigKind.SIMULATED.value,
                   help="the sensor and stage to drive (default: the physical simulator)")
    if not calibration:
        return
    p.add_argument("--calibration", dest="use_calibration", type=Path, default=None,
                   metavar="CALIBRATION_JSON",
                   help="triangulate with this calibration.json (stripescan calibrate) "
                        "instead of the rig's own; the simulator still renders with its truth")


def rigs_of(args: Any) -> Any:
    """The rig factory ``--rig`` names (a :data:`stripescan.devices.RigFactory`); a real
    rig's devices come from the settings' environment (``STRIPESCAN_SERIAL_PORT``, ...)."""
    from pydantic import ValidationError

    from stripescan.devices import device_config, rig_factory, with_calibration
    from stripescan.devices.factory import load_calibration
    from stripescan.rigkinds import RigKind
    from stripescan.settings import Settings

    kind: Any = getattr(args, "rig", RigKind.SIMULATED)
    try:
        devices = None
        if kind != RigKind.SIMULATED:
            devices = device_config(Settings(rig=kind))
        factory = rig_factory(kind, devices)
        path = getattr(args, "use_calibration", None)
        if path is None:
            return factory
        return with_calibration(factory, load_calibration(path))
    except ValidationError as exc:
        raise UsageError(f"--rig {kind}: {exc.errors()[0]['msg']}") from exc
    except ValueError as exc:
        raise UsageError(str(exc)) from exc
