"""The API against its own OpenAPI schema (schemathesis): whatever a client sends, no
5xx, every answer conforms to the schema (status codes, bodies, content types, the
Allow header of a 405), and what the schema forbids is refused.

The app as deployed (3D viewer on), called in-process (ASGI, its lifespan run once),
fault injection allowed, scans cut to 3 frames, Ta and Tb found on 2 profiles, set-point sweeps
to one profile and three widths (each swept once), simulated calibrations rendered and
calibrated once, so what the fuzzer starts stays short. Deterministic (derandomized), 50
examples an operation (``SCHEMA_EXAMPLES``); docs/reliability.md gives the longer run.

One check is left out: ``positive_data_acceptance`` (schema-valid input must be
accepted). The API refuses, with a 422 naming the field, what JSON Schema cannot
say: stop_mm after start_mm, target_px within band_px, 1 to 12 ids, a file that is
an image.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest
import schemathesis
from fastapi import FastAPI
from hypothesis import HealthCheck, settings
from schemathesis.checks import positive_data_acceptance
from schemathesis.python import asgi
from tests.api.conftest import make_settings

from stripescan.api import create_app
from stripescan.scan import setpoint
from stripescan.service import calibrating, queue, rigjobs
from stripescan.settings import Settings
from stripescan.sim.target import render_calibration_set as render

EXAMPLES = int(os.environ.get("SCHEMA_EXAMPLES", "50"))
"""Examples an operation; a longer run sets SCHEMA_EXAMPLES (docs/reliability.md)."""

schema = schemathesis.openapi.from_dict(
    create_app(Settings(host="127.0.0.1", data_dir=Path("unused"))).openapi()
)


@pytest.fixture(scope="module")
def app(tmp_path_factory: pytest.TempPathFactory) -> Iterator[FastAPI]:
    """The app every case is sent to, in-process (schemathesis runs its lifespan once)."""
    run_scan = queue.run_scan
    measure_set_point = rigjobs.measure_set_point
    find_set_point = setpoint.find_set_point
    find_ta_tb = rigjobs.find_ta_tb

    def short_scan(config: Any, **kwargs: Any) -> Any:
        return run_scan(replace(config, max_frames=3), **kwargs)

    swept: dict[tuple[str, float], Any] = {}

    def short_sweep(rig: Any, stages_mm: Any, *, method: Any = "paper", **kwargs: Any) -> Any:
        """One profile, one frame; each part, profile and method swept once (the fuzzer
        asks for the same ones again and again). Bad methods go through unchanged."""
        key = (rig.part.name, float(list(stages_mm)[0]), str(method))
        if key not in swept:
            if method == "smoothness":
                swept[key] = find_set_point(rig, [key[1]], widths_px=(6.0, 8.0, 10.0), frames=2)
            else:
                swept[key] = measure_set_point(rig, [key[1]], method=method, frames=1)
        return swept[key]

    def short_settle(part_name: str, **kwargs: Any) -> Any:
        return find_ta_tb(part_name, **kwargs, profiles=2)

    rendered = tmp_path_factory.mktemp("targets")
    run_calibration = calibrating.run_calibration
    calibrated: dict[bytes, Any] = {}

    def cached_targets(out_dir: Path, **kwargs: Any) -> Path:
        """The simulator's default targets, rendered once and copied (seconds each)."""
        if not (rendered / "manifest.json").exists():
            render(rendered)
        shutil.copytree(rendered, out_dir, dirs_exist_ok=True)
        return out_dir / "manifest.json"

    def cached_calibration(manifest: Path) -> Any:
        """One calibration per distinct manifest (the fuzzer repeats itself)."""
        key = Path(manifest).read_bytes()
        if key not in calibrated:
            calibrated[key] = run_calibration(manifest)
        return calibrated[key]

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(queue, "run_scan", short_scan)
        patch.setattr(rigjobs, "find_ta_tb", short_settle)
        patch.setattr(rigjobs, "measure_set_point", short_sweep)
        patch.setattr(calibrating, "render_simulated_set", cached_targets)
        patch.setattr(calibrating, "run_calibration", cached_calibration)
        settings_ = make_settings(tmp_path_factory.mktemp("schema"), allow_fault_injection=True,
                                  viewer=True)
        app = create_app(settings_)
        try:
            yield app
        finally:
            asgi.shutdown_lifespans()  # the scan worker and the viewer stop, ports free


@schema.parametrize()
@settings(max_examples=EXAMPLES, derandomize=True, database=None, deadline=None,
          suppress_health_check=list(HealthCheck))
def test_the_api_keeps_to_its_schema(case: schemathesis.Case, app: FastAPI) -> None:
    case.call_and_validate(app=app, timeout=60, excluded_checks=[positive_data_acceptance])
