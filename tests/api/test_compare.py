from __future__ import annotations

from fastapi.testclient import TestClient
from tests.api.conftest import SHORT, wait_status

from stripescan.scan import find_ta_tb


def test_compare_queues_ta_tb_and_adaptive_runs(client: TestClient) -> None:
    r = client.post("/api/compare", json={**SHORT, "controller": "secant"})
    assert r.status_code == 202, r.text
    body = r.json()
    ta, tb = find_ta_tb("plate_matt_ceramic", controller="secant")
    assert (body["ta_ms"], body["tb_ms"]) == (ta, tb)
    scans = body["scans"]
    assert [(s["mode"], s["exposure_ms"]) for s in scans[:2]] == [("fixed", ta), ("fixed", tb)]
    assert scans[2]["mode"] == "adaptive" and scans[2]["controller"] == "secant"
    assert {s["comparison_id"] for s in scans} == {body["comparison_id"]}
    ids = [s["id"] for s in scans]
    for sid in ids:
        assert wait_status(client, sid)["status"] == "finished"

    listed = client.get("/api/scans", params={"comparison_id": body["comparison_id"]}).json()
    assert listed["count"] == 3

    r = client.get("/api/compare", params={"ids": ",".join(reversed(ids))})
    assert r.status_code == 200
    runs = r.json()["runs"]
    assert [run["id"] for run in runs] == list(reversed(ids))
    for run in runs:
        assert len(run["trace"]) == run["frames"] == 9
        assert set(run["trace"][0]) == {"index", "stage_mm", "exposure_ms", "asw_px", "valid",
                                         "used"}
        assert "R_eff" in run["metrics"]


def test_compare_refuses_unknown_parts_and_ids(client: TestClient) -> None:
    r = client.post("/api/compare", json={"part": "nope"})
    assert r.status_code == 404
    assert r.json()["detail"].startswith("unknown part 'nope'")
    assert client.post("/api/compare", json={"part": "sphere", "controller": "x"}).status_code == 422
    r = client.get("/api/compare", params={"ids": "0" * 32})
    assert r.status_code == 404
    assert r.json() == {"detail": f"scan '{'0' * 32}' not found"}
    assert client.get("/api/compare", params={"ids": "../x"}).status_code == 404
    r = client.get("/api/compare", params={"ids": ", ,"})
    assert r.status_code == 422
    assert r.json() == {"detail": "ids: give 1 to 12 scan ids, got 0"}
    assert client.get("/api/compare").status_code == 422


def test_compare_at_a_set_point_of_its_own(client: TestClient) -> None:
    """Ta and Tb are settled into the band given, and all three runs aim at and are
    judged by it (the CLI's --target-px / --band-px)."""
    band = (5.6, 8.4)
    r = client.post("/api/compare", json={**SHORT, "target_px": 7.0, "band_px": list(band)})
    assert r.status_code == 202, r.text
    body = r.json()
    ta, tb = find_ta_tb("plate_matt_ceramic", target_px=7.0, band_px=band)
    assert (body["ta_ms"], body["tb_ms"]) == (ta, tb)
    assert ta < find_ta_tb("plate_matt_ceramic")[0]  # a narrower stripe needs less light
    for scan in body["scans"]:
        assert scan["config"]["band_px"] == list(band) and scan["config"]["target_px"] == 7.0
    for scan in body["scans"]:
        assert wait_status(client, scan["id"])["status"] == "finished"


def test_compare_refuses_a_bad_band(client: TestClient) -> None:
    r = client.post("/api/compare", json={**SHORT, "band_px": [8.0, 26.0]})
    assert r.status_code == 422
    assert "band_px" in r.json()["detail"] and "theta_w" in r.json()["detail"]
    r = client.post("/api/compare", json={**SHORT, "target_px": 12.0})
    assert r.status_code == 422
    assert "target_px" in r.json()["detail"] and "strictly inside" in r.json()["detail"]
    # a band given alone must hold the default set point (it was a 500 here)
    r = client.post("/api/compare", json={**SHORT, "band_px": [5.6, 8.4]})
    assert r.status_code == 422
    assert r.json()["detail"] == "target_px: must lie strictly inside band_px [5.6, 8.4], got 10"
    assert client.get("/api/scans").json()["count"] == 0  # nothing was queued


def test_compare_queues_the_runs_asked_for_by_label(client: TestClient) -> None:
    from stripescan.experiments.baselines import find_best_fixed
    from stripescan.experiments.compare import best_fixed_sweep_ms

    r = client.post("/api/compare", json={**SHORT, "runs": ["multi_exposure", "best_fixed",
                                                            "intensity"]})
    assert r.status_code == 202, r.text
    body = r.json()
    assert body["labels"] == ["best_fixed", "intensity", "multi_exposure"]
    ta, tb = body["ta_ms"], body["tb_ms"]
    sweep = find_best_fixed("plate_matt_ceramic", exposures_ms=best_fixed_sweep_ms(ta, tb))
    assert body["best_fixed_sweep"]["best_points_ms"] == sweep.best_points_ms
    assert body["best_fixed_sweep"]["frames"] == 8 * 9  # 8 exposures x 9 profiles
    fixed, intensity, multi = body["scans"]
    assert (fixed["mode"], fixed["exposure_ms"]) == ("fixed", sweep.best_points_ms)
    assert (intensity["mode"], intensity["controller"]) == ("adaptive", "intensity")
    assert multi["mode"] == "multi_exposure" and multi["config"]["exposures"] == 3
    done = [wait_status(client, s["id"]) for s in body["scans"]]
    assert [d["status"] for d in done] == ["finished"] * 3
    runs = client.get("/api/compare", params={"ids": ",".join(s["id"] for s in done)}).json()["runs"]
    assert runs[2]["metrics"]["frames"] == 3 * runs[0]["metrics"]["frames"]
    for run in runs:
        for key in ("points_per_frame", "scan_time_s", "truth_rmse_mm", "truth_bias_mm",
                    "truth_p95_mm"):
            assert run["metrics"][key] is not None, key
    r = client.post("/api/compare", json={**SHORT, "runs": ["Ta", "hdr"]})
    assert r.status_code == 422 and "runs" in r.json()["detail"]
