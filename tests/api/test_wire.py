"""A frame is declared once, by ``FrameRecord``: its fields are the frames.csv columns,
the properties of FramePublic / CompactFrame in ``/openapi.json`` and of the websocket
frame message, each read here by its own route (the dataclass, the CSV module, the
OpenAPI document, the messages' JSON schema, a real run's files and messages)."""

from __future__ import annotations

import csv
import dataclasses
import io
import json
from typing import Any

import pytest
from fastapi.testclient import TestClient
from tests.api.conftest import SHORT, start, wait_status

from stripescan.scan import FrameRecord, read_frames_csv

FIELDS = [f.name for f in dataclasses.fields(FrameRecord)]
FRAME_MESSAGE_EXTRA = {"type", "total_points", "progress"}


def _props(schema: dict[str, Any], name: str) -> dict[str, Any]:
    props: dict[str, Any] = schema[name]["properties"]
    return props


def test_the_csv_columns_are_the_dataclass_fields_in_order() -> None:
    assert list(FrameRecord.CSV_FIELDS) == FIELDS
    record = FrameRecord(index=3, time_s=0.25, stage_mm=12.5, exposure_ms=1.75, asw_px=None,
                         valid=True, effective_columns=640, points=600, next_exposure_ms=1.5,
                         in_band=True, used=True)
    out = io.StringIO()
    writer = csv.writer(out)
    writer.writerow(FrameRecord.CSV_FIELDS)
    writer.writerow(record.csv_row())
    header, row = list(csv.reader(io.StringIO(out.getvalue())))
    assert header == FIELDS and len(row) == len(FIELDS)
    assert read_frames_csv(out.getvalue().encode()) == [dataclasses.asdict(record)]


def test_the_frames_csv_reader_takes_every_field_type_back() -> None:
    text = (",".join(FIELDS) + "\n0,0.0,1.0,2.0,,0,0,0,2.6,0\n1,0.1,1.2,2.6,9.0,1,5,5,2.6,1\n"
            "bad,0.1,1.2,2.6,9.0,1,5,5,2.6,1\n2,0.2,1.4")
    records = read_frames_csv(text.encode())
    assert [r["index"] for r in records] == [0, 1]  # a bad row and a half-written one left out
    assert records[0]["asw_px"] is None and records[1]["asw_px"] == 9.0
    assert records[1]["valid"] is True and records[0]["in_band"] is False
    old = "index,time_s,stage_mm,exposure_ms,asw_px,valid,effective_columns,points,next_exposure_ms"
    oldest = read_frames_csv((old + "\n0,0,1,2,9,1,5,5,2\n").encode())[0]
    assert (oldest["valid"], oldest["in_band"], oldest["used"]) == (True, True, True)
    # before issue 15 a fixed run's "valid" was "gave points": read as used, valid = in_band
    fixed = read_frames_csv((old + ",in_band\n0,0,1,2,14,1,5,5,2,0\n").encode())[0]
    assert (fixed["valid"], fixed["in_band"], fixed["used"]) == (False, False, True)


def test_the_openapi_frame_schemas_are_the_dataclass_fields(client: TestClient) -> None:
    schemas = client.get("/openapi.json").json()["components"]["schemas"]
    public = _props(schemas, "FramePublic")
    # every field is required but those a file from before them lacks (their default)
    defaulted = {f.name for f in dataclasses.fields(FrameRecord)
                 if f.default is not dataclasses.MISSING}
    assert defaulted == {"in_band", "used", "kept_out_of_band"}  # issues 15 and 23
    assert list(public) == FIELDS
    assert set(schemas["FramePublic"]["required"]) == set(FIELDS) - defaulted
    for f in dataclasses.fields(FrameRecord):
        assert public[f.name]["description"] == f.metadata["description"]
    assert set(_props(schemas, "CompactFrame")) < set(FIELDS)
    trace = schemas["TracePublic"]["properties"]["frames"]["items"]["$ref"]
    assert trace == "#/components/schemas/FramePublic"


def test_the_frame_message_schema_is_the_dataclass_fields_and_the_run_totals(
    client: TestClient,
) -> None:
    defs = client.get("/api/schema/messages").json()["$defs"]
    assert set(_props(defs, "FrameMessage")) == set(FIELDS) | FRAME_MESSAGE_EXTRA
    batched = _props(defs, "FramesMessage")["frames"]["items"]["$ref"]
    assert batched.endswith("/FrameMessage")
    assert set(_props(defs, "CompactFrame")) < set(FIELDS)


@pytest.mark.timeout(120)
def test_a_real_run_writes_and_sends_exactly_the_fields(client: TestClient) -> None:
    scan = start(client, SHORT)
    with client.websocket_connect(f"/ws/scans/{scan['id']}") as ws:
        messages: list[dict[str, Any]] = []
        while not messages or messages[-1]["type"] != "end":
            message = ws.receive()
            if message.get("text") is not None:  # previews' JPEGs come as bytes
                messages.append(json.loads(message["text"]))
    assert wait_status(client, scan["id"])["status"] == "finished"
    frames = [m for m in messages if m["type"] == "frame"]
    frames += [f for m in messages if m["type"] == "frames" for f in m["frames"]]
    assert frames and all(set(f) == set(FIELDS) | FRAME_MESSAGE_EXTRA for f in frames)
    text = client.get(f"/api/scans/{scan['id']}/files/frames.csv").text
    rows = list(csv.DictReader(io.StringIO(text)))
    assert list(rows[0]) == FIELDS and len(rows) == len(frames) == 9
    trace = client.get(f"/api/scans/{scan['id']}/trace").json()["frames"]
    assert [list(f) for f in trace] == [FIELDS] * len(rows)
    for row, sent, kept in zip(rows, sorted(frames, key=lambda f: f["index"]), trace,
                               strict=True):
        assert int(row["index"]) == sent["index"] == kept["index"]
        assert float(row["exposure_ms"]) == sent["exposure_ms"] == kept["exposure_ms"]
        assert int(row["points"]) == sent["points"] == kept["points"]
        assert bool(int(row["valid"])) is sent["valid"] is kept["valid"]
