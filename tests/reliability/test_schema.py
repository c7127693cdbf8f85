"""The API against its own OpenAPI schema (schemathesis): whatever a client sends, no
5xx, every answer conforms to the schema (status codes, bodies, content types, the
Allow header of a 405), and what the schema forbids is refused.

A real server as deployed (3D viewer on) on free loopback ports, fault injection
allowed, scans cut to 3 frames and set-point sweeps to one profile and three widths,
so what the fuzzer starts stays short.
Deterministic (derandomized), at most 20 examples an operation.

One check is left out: ``positive_data_acceptance`` (schema-valid input must be
accepted). The API refuses, with a 422 naming the field, what JSON Schema cannot
say: stop_mm after start_mm, target_px within band_px, 1 to 12 ids, a file that is
an image.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest
import schemathesis
from hypothesis import HealthCheck, settings
from schemathesis.checks import positive_data_acceptance
from tests.api.conftest import make_settings
from tests.reliability.conftest import serving

from stripescan.api import create_app, manager, queue
from stripescan.settings import Settings

schema = schemathesis.openapi.from_dict(
    create_app(Settings(host="127.0.0.1", data_dir=Path("unused"))).openapi()
)


@pytest.fixture(scope="module")
def base_url(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    run_scan = queue.run_scan

    find_set_point = manager.find_set_point

    def short_scan(config: Any, **kwargs: Any) -> Any:
        return run_scan(replace(config, max_frames=3), **kwargs)

    def short_sweep(rig: Any, stages_mm: Any, **kwargs: Any) -> Any:
        return find_set_point(rig, list(stages_mm)[:1], widths_px=(6.0, 8.0, 10.0), frames=2)

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(queue, "run_scan", short_scan)
        patch.setattr(manager, "find_set_point", short_sweep)
        settings_ = make_settings(tmp_path_factory.mktemp("schema"), allow_fault_injection=True,
                                  viewer=True)
        with serving(create_app(settings_)) as url:
            yield url


@schema.parametrize()
@settings(max_examples=20, derandomize=True, database=None, deadline=None,
          suppress_health_check=list(HealthCheck))
def test_the_api_keeps_to_its_schema(case: schemathesis.Case, base_url: str) -> None:
    case.call_and_validate(base_url=base_url, timeout=30,
                           excluded_checks=[positive_data_acceptance])
