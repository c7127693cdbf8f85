"""One name and one colour per run, wherever it appears.

The operator UI (``frontend/names.js``) and the 3D view give a run the same name
(its label first when it has one, then part, mode, controller, exposure and step)
and the same colour, derived from its id alone: a run keeps its colour in a live
comparison, in History and in the 3D view. The two implementations are tested to
agree (tests/viewer/test_run_names.py).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from decimal import ROUND_HALF_UP, Decimal
from typing import Any

RUN_PALETTE: tuple[tuple[int, int, int], ...] = (
    (78, 121, 167),
    (242, 142, 43),
    (89, 161, 79),
    (225, 87, 89),
    (118, 183, 178),
    (237, 201, 72),
    (176, 122, 161),
    (255, 157, 167),
    (156, 117, 95),
    (186, 176, 172),
)
"""Distinct run colours (Tableau 10), the same list as names.js's ``RUN_COLORS``."""

_FNV_OFFSET = 0x811C9DC5
_FNV_PRIME = 0x01000193


def fnv1a(text: str) -> int:
    """The 32-bit FNV-1a hash of ``text``'s UTF-16 code units (what JavaScript's
    ``charCodeAt`` gives; run ids are ASCII, where the two agree with the bytes)."""
    h = _FNV_OFFSET
    units = text.encode("utf-16-le")
    for i in range(0, len(units), 2):
        h ^= units[i] | (units[i + 1] << 8)
        h = (h * _FNV_PRIME) & 0xFFFFFFFF
    return h


def run_color_index(run_id: str) -> int:
    """The run's colour, as an index into :data:`RUN_PALETTE` (fixed by its id)."""
    return fnv1a(run_id) % len(RUN_PALETTE)


def run_color(run_id: str) -> tuple[int, int, int]:
    """The run's colour, RGB 0..255 (fixed by its id)."""
    return RUN_PALETTE[run_color_index(run_id)]


def run_color_hex(run_id: str) -> str:
    """The run's colour as CSS ``#rrggbb``."""
    return "#{:02x}{:02x}{:02x}".format(*run_color(run_id))


def fixed(value: float, digits: int) -> str:
    """``value`` with ``digits`` decimals, ties away from zero on the exact binary
    value: what JavaScript's ``Number.prototype.toFixed`` writes."""
    quantum = Decimal(1).scaleb(-digits)
    return str(Decimal(value).quantize(quantum, rounding=ROUND_HALF_UP))


def run_name(run: Mapping[str, Any]) -> str:
    """A run's name for people: ``[label · ]part · mode · exposure · step`` (continuous
    motion: its speed, ``5.00 mm/s``, for the step); a turn
    (``config.motion`` rotary) is ``[label · ]part · turntable · step°``.

    Args:
        run: the run's fields as the API shows them (``label``, ``part``, ``mode``,
            ``controller``, ``exposure_ms``, and ``config`` with ``step_mm`` and, for
            multi-exposure runs, ``exposures``).

    Returns:
        e.g. ``"brown_convex · adaptive linear · 2.00 ms · 0.50 mm"``; the exposure of an
        adaptive run is its start, of a multi-exposure run the centre of its exposures.
    """
    config = run.get("config") or {}
    mode = run.get("mode")
    if mode == "fixed":
        what = "fixed"
    elif mode == "multi_exposure":
        what = f"multi-exposure ×{config.get('exposures', '?')}"
    else:
        what = f"adaptive {run.get('controller', '?')}"
    step, speed = config.get("step_mm"), config.get("speed_mm_s")
    parts = [
        str(run.get("part", "?")),
        what,
        f"{fixed(float(run.get('exposure_ms', 0.0)), 2)} ms",
        f"{fixed(float(speed), 2)} mm/s" if speed is not None
        else "default step" if step is None else f"{fixed(float(step), 2)} mm",
    ]
    if config.get("motion") == "rotary":  # a turn (an import): no exposure, a step in degrees
        step_deg = config.get("step_deg")
        parts = [str(run.get("part", "?")), "turntable",
                 "–" if step_deg is None else f"{fixed(float(step_deg), 2)}°"]
    label = run.get("label")
    if label:
        parts.insert(0, str(label))
    return " · ".join(parts)


def distinct_run_id(recent_ids: Iterable[str], new_id: Callable[[], str], *,
                    tries: int = 200) -> str:
    """A fresh run id whose colour none of ``recent_ids`` has (while the palette has
    one left): consecutive runs, the runs of one comparison among them, differ in
    colour, and each keeps its colour for good.

    Args:
        recent_ids: the ids of the runs created last (at most ``len(RUN_PALETTE) - 1``
            of them count).
        new_id: draws a fresh id (``stripescan.store.new_run_id``).
        tries: most ids drawn before the last one is taken as it is.
    """
    taken = {run_color_index(i) for i in list(recent_ids)[: len(RUN_PALETTE) - 1]}
    candidate = new_id()
    for _ in range(tries):
        if run_color_index(candidate) not in taken:
            break
        candidate = new_id()
    return candidate
