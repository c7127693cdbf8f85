"""One name and one colour per run: runnames.py and frontend/names.js agree.

The JavaScript module is run in node (Debian's nodejs) on the same runs; the
expected FNV-1a values come from the published test vectors of the hash.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import uuid
from pathlib import Path

import pytest

from stripescan.runnames import (
    RUN_PALETTE,
    distinct_run_id,
    fixed,
    fnv1a,
    run_color_hex,
    run_color_index,
    run_name,
)
from stripescan.store import new_run_id
from stripescan.viewer import run_color

NAMES_JS = Path(__file__).resolve().parents[2] / "frontend" / "names.js"

RUNS = [
    {"part": "brown_convex", "mode": "adaptive", "controller": "linear", "exposure_ms": 2.0,
     "label": None, "config": {"step_mm": 0.5}},
    {"part": "pink_concave", "mode": "fixed", "controller": "linear", "exposure_ms": 0.125,
     "label": "Ta", "config": {"step_mm": None}},
    {"part": "mickey_mouse", "mode": "multi_exposure", "controller": "linear",
     "exposure_ms": 1.005, "label": "", "config": {"step_mm": 0.25, "exposures": 3}},
    {"part": "aluminum_stamped", "mode": "adaptive", "controller": "secant",
     "exposure_ms": 2.675, "label": "reprocess 5b6f8d9a · gf · gravity", "config": {}},
    {"part": "imported: real_turntable", "mode": "fixed", "controller": "linear",
     "exposure_ms": 0.0, "label": None,
     "config": {"step_mm": None, "motion": "rotary", "step_deg": 18.0}},
    {"part": "sphere", "mode": "adaptive", "controller": "linear", "exposure_ms": 2.0,
     "label": None, "config": {"step_mm": None, "speed_mm_s": 5.0}},
]


def test_fnv1a_matches_the_published_vectors() -> None:
    # FNV-1a 32-bit test vectors (Fowler, Noll, Vo: "FNV hash" reference code).
    assert fnv1a("") == 0x811C9DC5
    assert fnv1a("a") == 0xE40C292C
    assert fnv1a("foobar") == 0xBF9CF968


def test_names_give_part_mode_exposure_and_step() -> None:
    assert run_name(RUNS[0]) == "brown_convex · adaptive linear · 2.00 ms · 0.50 mm"
    assert run_name(RUNS[1]) == "Ta · pink_concave · fixed · 0.13 ms · default step"
    assert run_name(RUNS[2]) == "mickey_mouse · multi-exposure ×3 · 1.00 ms · 0.25 mm"
    assert run_name(RUNS[4]) == "imported: real_turntable · turntable · 18.00°"
    assert run_name(RUNS[5]) == "sphere · adaptive linear · 2.00 ms · 5.00 mm/s"  # continuous
    # JavaScript's toFixed on the exact binary values: 0.125 -> 0.13, 1.005 (1.00499...) -> 1.00
    assert fixed(0.125, 2) == "0.13" and fixed(1.005, 2) == "1.00" and fixed(2.675, 2) == "2.67"


def test_colour_is_fixed_by_the_id_and_the_viewer_uses_the_palette() -> None:
    run_id = "5b6f8d9a" + "0" * 24
    assert run_color_index(run_id) == fnv1a(run_id) % 10
    assert run_color(run_color_index(run_id)) == RUN_PALETTE[fnv1a(run_id) % 10]
    assert run_color_hex(run_id) == "#{:02x}{:02x}{:02x}".format(*RUN_PALETTE[fnv1a(run_id) % 10])


def test_consecutive_ids_differ_in_colour() -> None:
    recent: list[str] = []
    for _ in range(30):
        new = distinct_run_id(recent, new_run_id)
        assert run_color_index(new) not in {run_color_index(i) for i in recent[:9]}
        recent.insert(0, new)


@pytest.mark.skipif(shutil.which("node") is None, reason="node is not installed")
def test_javascript_gives_the_same_names_and_colours() -> None:
    ids = [uuid.UUID(int=k * 7919 + 13).hex for k in range(40)] + [new_run_id() for _ in range(20)]
    script = (
        f"import * as n from {json.dumps(NAMES_JS.as_uri())};\n"
        "const input = JSON.parse(process.argv[1]);\n"
        "console.log(JSON.stringify({colors: input.ids.map((i) => n.runColor(i)),"
        " names: input.runs.map((r) => n.runName(r)), palette: n.RUN_COLORS}));\n"
    )
    out = subprocess.run(["node", "--input-type=module", "-e", script,
                          json.dumps({"ids": ids, "runs": RUNS})],
                         capture_output=True, text=True, timeout=30, check=True)
    got = json.loads(out.stdout)
    assert got["palette"] == ["#{:02x}{:02x}{:02x}".format(*c) for c in RUN_PALETTE]
    assert got["colors"] == [run_color_hex(i) for i in ids]
    assert got["names"] == [run_name(r) for r in RUNS]
