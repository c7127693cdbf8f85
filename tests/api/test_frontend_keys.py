"""The browser and the server cannot drift: every field the UI's JavaScript reads from
a message, a run, a frame, a part or the workstation's configuration is a property of
that object's schema, in ``/openapi.json`` or in the websocket messages' JSON schema
(``/api/schema/messages``). A key renamed on either side fails here."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

FRONTEND = Path(__file__).resolve().parents[2] / "frontend"

WS = ("StateMessage", "FrameMessage", "FramesMessage", "PreviewMessage", "EndMessage")
FRAMES = ("FrameMessage", "FramePublic", "CompactFrame")  # live frames, /trace, state traces
CFG = {"cfg": ("ConfigPublic",)}
DEFAULTS = {"defaults": ("ConfigDefaultsPublic",)}
LIMITS = {"limits": ("ConfigLimitsPublic",)}
SCAN = ("ScanPublic",)

READERS: dict[str, dict[str, tuple[str, ...]]] = {
    "live.js": {"msg": WS, "f": FRAMES, "meta": ("PreviewMessage",), "scan": SCAN,
                "config": ("ScanCreate",), **CFG, **DEFAULTS},
    "compare.js": {"r": ("CompareRun",), "f": ("CompactFrame",), "now": SCAN},
    "history.js": {"scan": SCAN, "after": SCAN, "s": SCAN, "storage": ("StoragePublic",),
                   "v": ("JobVerdictPublic",)},
    "historyrows.js": {"s": SCAN, "verdict": ("JobVerdictPublic",), "scan": SCAN},
    "runstore.js": {"msg": ("RunsMessage", "RunMessage", "RunDeletedMessage"),
                    "scan": SCAN, "prev": SCAN, "next": SCAN, "a": SCAN},
    "app.js": {"scan": SCAN, "health": ("HealthPublic",), **DEFAULTS,
               "res": ("ComparisonPublic", "SetPointPublic", "ViewerShown"),
               "r": ("SetPointRowPublic",)},
    "setup.js": {"part": ("PartPublic",), **CFG, **DEFAULTS, **LIMITS},
    "parts.js": {"p": ("PartPublic",), "part": ("PartPublic",), **CFG},
    "profiler.js": {"msg": ("PreviewMessage",), "profile": ("LiveProfile",),
                    "cur": ("LiveProfile",), "prev": ("LiveProfile",),
                    "cs": ("CrossSectionPublic",), "f": ("GaussFitPublic",), "scan": SCAN},
    "heightmap.js": {"m": ("HeightMapPublic",), "map": ("HeightMapPublic",), "scan": SCAN},
    "recipes.js": {"recipe": ("RecipePublic",), "body": ("ScanCreate",)},
    "measure.js": {"job": ("JobPublic",), "r": ("JobResultPublic",),
                   "t": ("ToolResultPublic", "ToolPreviewPublic"),
                   "res": ("JobMeasurePublic",),
                   "jobs": ("JobsPublic",)},
    "mapdraw.js": {"m": ("HeightMapPublic",)},
    "jobtrends.js": {"job": ("JobPublic",), "r": ("JobResultPublic",), "jobs": ("JobsPublic",),
                     "answer": ("JobResultsPublic",)},
    "profileplot.js": {"tool": ("ToolPreviewPublic",), "m": ("MarkPublic",)},
    "trend.js": {"r": ("JobResultPublic",), "t": ("ToolResultPublic",),
                 "found": ("ToolResultPublic",)},
}
"""Per file: which object a variable name holds there, as the schemas it may be."""

DESTRUCTURED = re.compile(
    r"\{\s*([\w\s,]+?)\s*\}\s*=\s*await\s+api\.get\(\s*([\"`])(.+?)\2"
)
"""``const { frames } = await api.get(`/api/scans/${id}/trace`)`` and the like."""


def code(name: str) -> str:
    """A frontend file without its comment lines."""
    lines = (FRONTEND / name).read_text().splitlines()
    return "\n".join(ln for ln in lines if not ln.lstrip().startswith(("//", "*", "/*")))


def reads(text: str, variable: str) -> set[str]:
    """The properties read from ``variable`` (``v.key`` and ``v?.key``)."""
    pattern = rf"(?<![\w$]){re.escape(variable)}\??\.([A-Za-z_$][\w$]*)"
    return set(re.findall(pattern, text))


@pytest.fixture(scope="module")
def schemas() -> dict[str, Any]:
    """Every named schema: the OpenAPI components and the websocket messages' $defs."""
    import os
    import tempfile

    from stripescan.api import create_app
    from stripescan.settings import Settings

    for key in [k for k in os.environ if k.startswith("STRIPESCAN_")]:
        os.environ.pop(key)
    with tempfile.TemporaryDirectory() as tmp, TestClient(
        create_app(Settings(viewer=False, data_dir=Path(tmp), allowed_hosts=["testserver"]))
    ) as client:
        spec = client.get("/openapi.json").json()
        messages = client.get("/api/schema/messages").json()
    named: dict[str, Any] = {**spec["components"]["schemas"], **messages["$defs"]}
    named["__paths__"] = spec["paths"]
    return named


def properties(schemas: dict[str, Any], names: tuple[str, ...]) -> set[str]:
    return {p for n in names for p in schemas[n]["properties"]}


@pytest.mark.parametrize("name", sorted(READERS))
def test_every_key_the_ui_reads_is_in_the_schema(name: str, schemas: dict[str, Any]) -> None:
    text = code(name)
    for variable, models in READERS[name].items():
        keys = reads(text, variable)
        assert keys, f"{name} reads nothing from {variable!r}: update READERS"
        unknown = keys - properties(schemas, models)
        assert not unknown, f"{name}: {variable}.{sorted(unknown)} not in {'/'.join(models)}"


def _response_schema(paths: dict[str, Any], js_path: str) -> str:
    """The 200 response's schema name of the route a JS path (with ``${...}``) calls."""
    concrete = re.sub(r"\$\{[^}]*\}", "X", js_path).split("?")[0]
    for template, item in paths.items():
        if re.fullmatch(re.sub(r"\{[^}]+\}", "[^/]+", template), concrete) and "get" in item:
            ref = item["get"]["responses"]["200"]["content"]["application/json"]["schema"]
            return str(ref["$ref"]).rsplit("/", 1)[-1]
    raise AssertionError(f"no GET route for {js_path}")


def test_every_key_destructured_from_an_api_answer_is_in_its_schema(
    schemas: dict[str, Any],
) -> None:
    found = 0
    for path in sorted(FRONTEND.glob("*.js")):
        for names, _, js_path in DESTRUCTURED.findall(code(path.name)):
            model = _response_schema(schemas["__paths__"], js_path)
            keys = {k.strip() for k in names.split(",") if k.strip()}
            unknown = keys - set(schemas[model]["properties"])
            assert not unknown, f"{path.name}: {sorted(unknown)} not in {model} ({js_path})"
            found += 1
    assert found >= 5  # /trace twice, /compare, /scans, /parts


def test_the_ui_keeps_no_copy_of_the_default_band_or_the_limits() -> None:
    """The defaults and limits come from GET /api/config, not from numbers in the UI."""
    copies = re.compile(
        r"\[\s*8\s*,\s*12\s*\]|8–12|\[\s*0\.05\s*,\s*50\s*\]|"
        r"id=\"(band-lo|band-hi|target-px|exposure-ms)\"[^>]*\b(min|max|value)="
    )
    for path in sorted(FRONTEND.glob("*.[jh]*")):
        for number, line in enumerate(path.read_text().splitlines(), 1):
            assert not copies.search(line), f"{path.name}:{number}: {line.strip()}"
