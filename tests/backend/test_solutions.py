"""End to end through the API with jobs run synchronously (the task functions called directly):
processing, series decimation, two solutions, trajectory CSV, comparison, cancel/retry."""

from __future__ import annotations

import csv
import io
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from backend_testutil import folder_files, stored_keys
from fastapi.testclient import TestClient

from backend.config import Settings
from backend.db import Database
from backend.jobs.tasks import execute
from backend.storage import get_store, keys

TRAJ = ["gps_week", "gps_sow", "north_m", "east_m", "v_north_m_s", "v_east_m_s", "heading_deg",
        "sd_north_m", "sd_east_m", "sd_heading_deg"]


def _upload_and_process(client: TestClient, db: Database, settings: Settings,
                        folder: Path) -> dict:
    r = client.post("/api/v1/recordings", files=folder_files(folder))
    assert r.status_code == 201, r.text
    rec = r.json()
    assert execute(db, settings, rec["job"]["id"]) == "succeeded"
    rec = client.get(f"/api/v1/recordings/{rec['id']}").json()
    assert rec["status"] == "ready", rec["error"]
    return rec


def _check_processed(client: TestClient, settings: Settings, rec: dict) -> None:
    assert {"imu", "time_reference", "gps_carrier_phase"} <= set(rec["series"])
    assert rec["duration_s"] > 100 and rec["report"]["recording"]["n_samples"] > 1000
    assert rec["job"]["status"] == "succeeded" and rec["job"]["progress"] == 1.0
    # series decimation against the full Parquet table
    full = pq.read_table(get_store(settings).local_path(keys.processed(rec["id"], "imu.parquet")))
    fz = full.column("omega_z_deg_s").to_numpy()
    s = client.get(f"/api/v1/recordings/{rec['id']}/series/imu",
                   params={"max_points": 300, "fields": "omega_z_deg_s,f_x_m_s2"}).json()
    assert s["n_total"] == full.num_rows and s["decimated"] is True
    assert len(s["t_gps_s"]) <= 300 and set(s["fields"]) == {"omega_z_deg_s", "f_x_m_s2"}
    assert max(s["fields"]["omega_z_deg_s"]) == pytest.approx(float(np.nanmax(fz)))
    assert min(s["fields"]["omega_z_deg_s"]) == pytest.approx(float(np.nanmin(fz)))
    assert s["t_gps_s"] == sorted(s["t_gps_s"])
    t = full.column("t_gps_s").to_numpy()
    t0, t1 = float(t[100]), float(t[149])
    w = client.get(f"/api/v1/recordings/{rec['id']}/series/imu",
                   params={"t0": t0, "t1": t1, "fields": "f_x_m_s2"}).json()
    assert w["n_total"] == 50 and w["decimated"] is False and w["t_gps_s"][0] == t0
    bad = client.get(f"/api/v1/recordings/{rec['id']}/series/imu", params={"fields": "nope"})
    assert bad.status_code == 422 and "nope" in bad.json()["error"]["message"]
    assert client.get(f"/api/v1/recordings/{rec['id']}/series/unknown").status_code == 404
    cols = client.get(f"/api/v1/recordings/{rec['id']}/series/imu/columns").json()
    assert cols["n_rows"] == full.num_rows and "t_gps_s" in cols["columns"]


def _run_two_solutions(client: TestClient, db: Database, settings: Settings,
                       rec: dict) -> list[dict]:
    r = client.post(f"/api/v1/recordings/{rec['id']}/solutions:batch", json={"configs": [
        {"name": "cp 1 s", "config": {"update": {"every_s": 1}}},
        {"name": "cp 4 s", "config": {"update": {"every_s": 4}}},
    ]})
    assert r.status_code == 202, r.text
    sols = r.json()["items"]
    assert [s["status"] for s in sols] == ["queued", "queued"]
    for s in sols:
        assert s["config"]["update"] == {"every_s": float(s["name"].split()[1])}
        assert s["code_version"]
        assert execute(db, settings, s["job"]["id"]) == "succeeded"
    return [client.get(f"/api/v1/solutions/{s['id']}").json() for s in sols]


def _check_solutions(client: TestClient, sols: list[dict]) -> None:
    for s in sols:
        assert s["status"] == "succeeded", s["error"]
        assert s["metrics"]["horizontal_rms_m"] >= 0
    one, four = sols
    assert one["metrics"]["n_updates"] > four["metrics"]["n_updates"]
    # series, gps, innovations
    ser = client.get(f"/api/v1/solutions/{one['id']}/series",
                     params={"fields": "fused_north_m,err_horizontal_m", "max_points": 500}).json()
    assert len(ser["t_gps_s"]) <= 500 and ser["decimated"]
    g = client.get(f"/api/v1/solutions/{one['id']}/gps", params={"fields": "north_m,used"})
    assert g.status_code == 200 and g.json()["n_total"] > 0
    inn = client.get(f"/api/v1/solutions/{one['id']}/innovations").json()
    assert inn["n_total"] == pytest.approx(one["metrics"]["n_updates"], abs=1)
    # trajectory CSV, both kinds
    for which in ("fused", "ins"):
        r = client.get(f"/api/v1/solutions/{one['id']}/trajectory.csv", params={"which": which})
        assert r.status_code == 200 and r.headers["content-type"].startswith("text/csv")
        rows = list(csv.reader(io.StringIO(r.text)))
        assert rows[0] == TRAJ
        assert len(rows) - 1 == ser["n_total"]
        assert all(len(x) == len(TRAJ) for x in rows[1:50])
        week = {x[0] for x in rows[1:]}
        assert len(week) <= 2 and all(w.isdigit() for w in week)
    fused = list(csv.reader(io.StringIO(client.get(
        f"/api/v1/solutions/{one['id']}/trajectory.csv").text)))
    ins = list(csv.reader(io.StringIO(client.get(
        f"/api/v1/solutions/{one['id']}/trajectory.csv?which=ins").text)))
    assert fused[-1][2] != ins[-1][2]  # fused and free INS differ at the end
    pqr = client.get(f"/api/v1/solutions/{one['id']}/series.parquet")
    assert pqr.status_code == 200
    tbl = pq.read_table(io.BytesIO(pqr.content))
    assert tbl.num_rows == ser["n_total"] and "fused_heading_deg" in tbl.column_names
    # sort by a metric
    lst = client.get("/api/v1/solutions", params={"sort": "metrics.n_updates"}).json()
    assert [x["id"] for x in lst["items"]] == [four["id"], one["id"]]
    lst = client.get("/api/v1/solutions", params={"sort": "-metrics.n_updates"}).json()
    assert [x["id"] for x in lst["items"]] == [one["id"], four["id"]]
    # comparison
    r = client.post("/api/v1/comparisons", json={"solution_ids": [one["id"], four["id"]],
                                                 "baseline_id": four["id"]})
    assert r.status_code == 201, r.text
    comp = r.json()
    assert comp["config_differences"] == {"update.every_s": {one["id"]: 1.0, four["id"]: 4.0}}
    rows = {x["solution_id"]: x for x in comp["metrics"]["rows"]}
    assert rows[four["id"]]["delta_vs_baseline"]["n_updates"] == 0
    assert rows[one["id"]]["delta_vs_baseline"]["n_updates"] == (
        one["metrics"]["n_updates"] - four["metrics"]["n_updates"])
    assert client.get(f"/api/v1/comparisons/{comp['id']}").json() == comp


def _check_downloads(client: TestClient, rec: dict, sols: list[dict]) -> None:
    """Columns, compression, the HTML reports and the GeoJSON / KML exports."""
    import re
    import xml.etree.ElementTree as ET

    one, four = sols
    cols = client.get(f"/api/v1/solutions/{one['id']}/series/columns").json()
    assert {"t_gps_s", "fused_north_m", "err_horizontal_m"} <= set(cols["columns"])
    assert client.get(f"/api/v1/solutions/{one['id']}/gps/columns").json()["n_rows"] > 0
    # compressed when the client accepts gzip (the raw body is gzip, smaller than the JSON)
    r = client.get(f"/api/v1/solutions/{one['id']}/series",
                   params={"fields": "fused_north_m,fused_east_m", "max_points": 4000},
                   headers={"Accept-Encoding": "gzip"})
    assert r.headers["content-encoding"] == "gzip"
    assert len(r.content) > 3 * int(r.headers["content-length"])  # decoded vs on the wire
    # the HTML report: self-contained (plotly.js inline), metrics, configuration, figures
    r = client.get(f"/api/v1/solutions/{one['id']}/report.html")
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/html")
    page = r.text
    assert "<script src=" not in page and "Plotly.newPlot" in page
    assert "horizontal error RMS, while driving" in page and "update.every_s" in page
    figs = re.findall(r'data-figure="([a-z_]+)"', page)
    assert {"trajectory", "north", "east", "heading", "sigma_position", "error",
            "innovation_north_m", "nis"} <= set(figs)
    r = client.get("/api/v1/comparisons/report.html",
                   params={"solution_ids": f"{one['id']},{four['id']}",
                           "baseline_id": four["id"]})
    assert r.status_code == 200 and "Configuration differences" in r.text
    assert "update.every_s" in r.text and 'data-figure="compare_d_heading"' in r.text
    bad = client.get("/api/v1/comparisons/report.html",
                     params={"solution_ids": one["id"], "baseline_id": "nope"})
    assert bad.status_code == 422
    # GeoJSON (lon, lat near the base) and KML
    g = client.get(f"/api/v1/solutions/{one['id']}/trajectory.geojson").json()
    line = g["features"][0]["geometry"]
    base = rec["report"]["recording"]["base_llh"]
    assert line["type"] == "LineString" and len(line["coordinates"]) > 100
    lon, lat, _ = line["coordinates"][0]
    assert abs(lat - base[0]) < 0.05 and abs(lon - base[1]) < 0.05
    assert len(g["features"][0]["properties"]["t_gps_s"]) == len(line["coordinates"])
    k = client.get(f"/api/v1/solutions/{one['id']}/trajectory.kml", params={"which": "ins"})
    assert k.headers["content-type"].startswith("application/vnd.google-earth.kml+xml")
    root = ET.fromstring(k.content)
    ns = {"k": "http://www.opengis.net/kml/2.2"}
    coords = root.find(".//k:LineString/k:coordinates", ns)
    assert coords is not None and len(coords.text.split()) > 100


def test_simulated_recording_end_to_end(client: TestClient, db: Database, settings: Settings,
                                        sim_dir: Path) -> None:
    rec = _upload_and_process(client, db, settings, sim_dir)
    _check_processed(client, settings, rec)
    sols = _run_two_solutions(client, db, settings, rec)
    _check_solutions(client, sols)
    _check_downloads(client, rec, sols)
    # delete one solution, then the recording: results and blobs go
    assert client.delete(f"/api/v1/solutions/{sols[0]['id']}").status_code == 204
    assert stored_keys(settings, keys.result(sols[0]["id"])) == []
    assert client.delete(f"/api/v1/recordings/{rec['id']}").status_code == 204
    assert client.get(f"/api/v1/solutions/{sols[1]['id']}").status_code == 404
    assert stored_keys(settings, keys.result(sols[1]["id"])) == []
    assert stored_keys(settings, keys.processed(rec["id"])) == []
    assert stored_keys(settings, keys.BLOBS + "/") == []


def test_sample_end_to_end(client: TestClient, db: Database, settings: Settings,
                           sample_dir: Path) -> None:
    rec = _upload_and_process(client, db, settings, sample_dir)
    _check_processed(client, settings, rec)
    sols = _run_two_solutions(client, db, settings, rec)
    _check_solutions(client, sols)
    assert sols[0]["metrics"]["reference"] == "truth"  # truth.csv was uploaded with the run


def test_bad_config_names_key(client: TestClient, sim_dir: Path) -> None:
    rec = client.post("/api/v1/recordings", files=folder_files(sim_dir)).json()
    r = client.post(f"/api/v1/recordings/{rec['id']}/solutions",
                    json={"config": {"noise": {"q_position_mm": 1}}})
    assert r.status_code == 422
    err = r.json()["error"]
    assert err["code"] == "config_error"
    assert err["details"][0]["field"] == "config.noise.q_position_mm"
    r = client.post(f"/api/v1/recordings/{rec['id']}/solutions:batch",
                    json={"configs": [{"config": {}}, {"config": {"loop": "sideways"}}]})
    assert r.status_code == 422 and r.json()["error"]["details"][0]["field"] == "configs[1].loop"
    assert client.get("/api/v1/solutions").json()["total"] == 0


def test_cancel_retry_and_events(client: TestClient, db: Database, settings: Settings,
                                 sim_dir: Path) -> None:
    rec = client.post("/api/v1/recordings", files=folder_files(sim_dir)).json()
    job_id = rec["job"]["id"]
    r = client.post(f"/api/v1/jobs/{job_id}/cancel")
    assert r.status_code == 200 and r.json()["status"] == "cancelled"
    assert client.get(f"/api/v1/recordings/{rec['id']}").json()["status"] == "failed"
    assert client.post(f"/api/v1/jobs/{job_id}/cancel").status_code == 409
    assert execute(db, settings, job_id) == "not_queued"
    with client.stream("GET", f"/api/v1/jobs/{job_id}/events") as ev:
        text = "".join(ev.iter_text())
    assert text.startswith("event: end\n") and '"status": "cancelled"' in text
    r = client.post(f"/api/v1/jobs/{job_id}/retry")
    assert r.status_code == 202
    new = r.json()
    assert new["attempt"] == 2 and new["retry_of"] == job_id and new["status"] == "queued"
    assert client.get(f"/api/v1/recordings/{rec['id']}").json()["job"]["id"] == new["id"]
    t = time.monotonic()
    assert execute(db, settings, new["id"]) == "succeeded"
    assert time.monotonic() - t < 120
    assert client.get(f"/api/v1/recordings/{rec['id']}").json()["status"] == "ready"
    jobs = client.get("/api/v1/jobs", params={"recording_id": rec["id"]}).json()
    assert jobs["total"] == 2
    assert client.post(f"/api/v1/jobs/{new['id']}/retry").status_code == 409


def test_job_timeout_is_recorded(client: TestClient, db: Database, settings: Settings,
                                 sim_dir: Path) -> None:
    rec = client.post("/api/v1/recordings", files=folder_files(sim_dir)).json()
    quick = settings.model_copy(update={"JOB_TIMEOUT_S": 1e-6})
    from sqlalchemy import update

    from backend.models import Job

    with db.session() as s:
        s.execute(update(Job).where(Job.id == rec["job"]["id"]).values(timeout_s=None))
    assert execute(db, quick, rec["job"]["id"]) == "failed"
    job = client.get(f"/api/v1/jobs/{rec['job']['id']}").json()
    assert job["error"]["code"] == "timeout" and job["finished_at"] is not None
    r = client.get(f"/api/v1/recordings/{rec['id']}").json()
    assert r["status"] == "failed" and r["error"]["code"] == "timeout"


def test_processing_error_recorded_on_job(client: TestClient, db: Database,
                                          settings: Settings, sim_dir: Path) -> None:
    """A run whose time-reference channel is flat has no PPS: the job fails naming the DAQ."""
    import json

    run = json.loads((sim_dir / "run.json").read_text())
    if run["daq_encoding"] != "text":
        pytest.skip("simulated DAQ is binary")
    files = []
    for field, (name, content) in folder_files(sim_dir):
        if name == run["daq_file"]:
            out = []
            for ln in content.decode().splitlines():
                if ln and ln[0] not in "#%":
                    vals = ln.split()
                    vals[run["daq_channels"].index("time_reference")] = "0.0"
                    ln = " ".join(vals)
                out.append(ln)
            content = ("\n".join(out) + "\n").encode()
        files.append((field, (name, content)))
    # the upload refuses it at once (422, tests/backend/test_bad_inputs.py); with that check off
    # (UPLOAD_PREPROCESS_CHECK=false) the processing job finds it
    assert client.post("/api/v1/recordings", files=files).status_code == 422
    from backend.main import create_app

    settings = settings.model_copy(update={"UPLOAD_PREPROCESS_CHECK": False})
    client = TestClient(create_app(settings, db))
    rec = client.post("/api/v1/recordings", files=files).json()
    assert execute(db, settings, rec["job"]["id"]) == "failed"
    r = client.get(f"/api/v1/recordings/{rec['id']}").json()
    assert r["status"] == "failed" and r["error"]["code"] == "processing_error"
    assert r["error"]["details"][0]["file"] == run["daq_file"]
    r = client.post(f"/api/v1/recordings/{rec['id']}/solutions", json={})
    assert r.status_code == 409


def test_bundle_assets_cached_immutable(db: Database, settings: Settings,
                                        tmp_path: Path) -> None:
    """Hashed bundle files: a year, immutable; index.html revalidated; both compressed."""
    from backend.main import create_app

    dist = tmp_path / "dist"
    (dist / "assets").mkdir(parents=True)
    (dist / "index.html").write_text("<!doctype html><script src='assets/index-abc123.js'>"
                                     "</script>" + " " * 2000)
    (dist / "assets" / "index-abc123.js").write_text("console.log('x');\n" * 500)
    app = create_app(settings.model_copy(update={"FRONTEND_DIST": dist}), db,
                     check_migrations=False)
    with TestClient(app) as c:
        js = c.get("/assets/index-abc123.js", headers={"Accept-Encoding": "gzip"})
        assert js.status_code == 200
        assert js.headers["cache-control"] == "public, max-age=31536000, immutable"
        assert js.headers["content-encoding"] == "gzip"
        page = c.get("/", headers={"Accept-Encoding": "gzip"})
        assert page.headers["cache-control"] == "no-cache"
        assert c.get("/assets/missing.js").status_code == 404
