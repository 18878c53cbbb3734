"""The configuration matrix through the API: simulated recordings of each input kind uploaded
with and without truth, drawn configurations (tests/fusion/test_config_matrix.py's strategy)
and the paper's grid solved through the solve jobs, every response parsed strictly. A solution
succeeds with complete results and metrics that say what they cover, or is refused with a 422
naming the setting before any job runs."""

from __future__ import annotations

import csv
import io
import json
import os
import sys
from pathlib import Path
from typing import Any

import pytest
from backend_testutil import folder_files
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, given, note
from hypothesis import settings as hsettings
from matrix_recordings import make_recording

from backend.config import Settings
from backend.db import Database
from backend.jobs.tasks import execute
from fusion.jsonout import loads_strict

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "fusion"))
from test_config_matrix import INVALID, configs  # noqa: E402  (the fusion matrix's strategy)

API_EXAMPLES = max(1, int(os.environ.get("MATRIX_API_EXAMPLES", "6")))
API_KINDS = ("daq_text", "daq_float64_outage", "imulog_tag")
TRAJ = ["gps_week", "gps_sow", "north_m", "east_m", "v_north_m_s", "v_east_m_s", "heading_deg",
        "sd_north_m", "sd_east_m", "sd_heading_deg"]
pytestmark = pytest.mark.filterwarnings("ignore::hypothesis.errors.HypothesisWarning")


@pytest.fixture(scope="session")
def api_recordings(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("matrix-api")
    return {k: make_recording(k, root / k) for k in API_KINDS}


def strict(r: Any) -> Any:
    """The response body, parsed strictly (no NaN / Infinity)."""
    return loads_strict(r.content)


def _upload(client: TestClient, db: Database, settings: Settings, folder: Path,
            truth: bool) -> dict[str, Any]:
    r = client.post("/api/v1/recordings", files=folder_files(
        folder, exclude=() if truth else ("truth.csv", "truth_extra.json")))
    assert r.status_code in (200, 201), r.text
    rec = strict(r)
    if rec["status"] != "ready":
        assert execute(db, settings, rec["job"]["id"]) == "succeeded"
    rec = strict(client.get(f"/api/v1/recordings/{rec['id']}"))
    assert rec["status"] == "ready", rec["error"]
    return rec


def _outages_sow(rec: dict[str, Any], fractions: list[list[float]] | None) -> list[list[float]]:
    r = rec["report"]["recording"]
    sow0, dur = float(r["start_gps_sow"]), float(r["duration_s"])
    out = []
    for a, d in fractions or []:
        lo, hi = sow0 + a * dur, sow0 + (a + d) * dur
        if hi < 604800.0:
            out.append([round(lo, 3), round(hi, 3)])
    return out


def _solve(client: TestClient, db: Database, settings: Settings, rec: dict[str, Any],
           cfg: dict[str, Any], truth: bool) -> None:
    r = client.post(f"/api/v1/recordings/{rec['id']}/solutions", json={"config": cfg})
    has = rec["report"]["recording"]["gps_solutions"]
    if cfg.get("gps_solution", "carrier_phase") not in has:
        assert r.status_code == 422, r.text
        err = strict(r)["error"]
        assert err["details"][0]["field"] == "config.gps_solution"
        return
    assert r.status_code == 202, r.text
    sol = strict(r)
    assert execute(db, settings, sol["job"]["id"]) == "succeeded"
    sol = strict(client.get(f"/api/v1/solutions/{sol['id']}"))
    assert sol["status"] == "succeeded", sol["error"]
    m = sol["metrics"]
    assert m["reference"] == ("truth" if truth else "carrier_phase")
    cov = m["coverage"]
    assert cov["scored_samples"] > 0 and set(cov["unscored_s"]) >= (
        {"no_reference"} if truth else {"outages", "float_epochs"})
    if not truth:
        assert cov["scored_epochs"] > 0
        w = m["withheld"]["fused"]
        assert w["coverage"]["scored_epochs"] == w["n_epochs"]
        if cfg.get("gps_solution") == "pseudorange":
            assert w["n_epochs"] > 0 and w["rms_m"] is not None
    assert m["horizontal_rms_m"] is not None
    csv_r = client.get(f"/api/v1/solutions/{sol['id']}/trajectory.csv")
    assert csv_r.status_code == 200
    rows = list(csv.reader(io.StringIO(csv_r.text)))
    assert rows[0] == TRAJ and len(rows) - 1 == rec["report"]["recording"]["n_samples"]
    series = strict(client.get(f"/api/v1/solutions/{sol['id']}/series",
                               params={"max_points": 200}))
    assert series["n_total"] == rec["report"]["recording"]["n_samples"]


@pytest.mark.parametrize("truth", [False, True], ids=["no-truth", "truth"])
@pytest.mark.parametrize("kind", API_KINDS)
def test_drawn_configurations_through_the_api(client: TestClient, db: Database,
                                              settings: Settings, api_recordings, kind: str,
                                              truth: bool) -> None:
    rec = _upload(client, db, settings, api_recordings[kind], truth)

    @hsettings(max_examples=API_EXAMPLES, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow])
    @given(doc=configs())
    def run(doc: dict[str, Any]) -> None:
        cfg = {k: v for k, v in doc.items() if k != "outages_fraction"}
        if "outages_fraction" in doc:
            cfg["outages_gps_sow"] = _outages_sow(rec, doc["outages_fraction"])
        note(f"kind={kind} truth={truth} config={json.dumps(cfg)}")
        _solve(client, db, settings, rec, cfg, truth)

    run()


PAPER_GRID = {
    "lkf cp 4 s": {"update": {"every_s": 4}},
    "lkf pr 1 s": {"gps_solution": "pseudorange"},
    "aug nhc zupt rts cp 4 s": {"model": "augmented", "smoother": True, "update": {"every_s": 4}},
    "aug rts outage": {"model": "augmented", "smoother": True, "outages_fraction": [[0.7, 0.1]]},
}


@pytest.mark.parametrize("kind", API_KINDS)
def test_paper_grid_through_the_api(client: TestClient, db: Database, settings: Settings,
                                    api_recordings, kind: str) -> None:
    rec = _upload(client, db, settings, api_recordings[kind], truth=False)
    for doc in PAPER_GRID.values():
        cfg = {k: v for k, v in doc.items() if k != "outages_fraction"}
        if "outages_fraction" in doc:
            cfg["outages_gps_sow"] = _outages_sow(rec, doc["outages_fraction"])
        _solve(client, db, settings, rec, cfg, truth=False)


def test_invalid_settings_refused_with_422_naming_them(client: TestClient, db: Database,
                                                       settings: Settings,
                                                       api_recordings) -> None:
    rec = _upload(client, db, settings, api_recordings["daq_text"], truth=False)
    n_jobs = strict(client.get("/api/v1/jobs"))["total"]
    for edit, key in INVALID:
        r = client.post(f"/api/v1/recordings/{rec['id']}/solutions", json={"config": edit})
        assert r.status_code == 422, r.text
        err = strict(r)["error"]
        assert err["details"][0]["field"] == f"config.{key}", err
        assert key in err["message"]
        r = client.post(f"/api/v1/recordings/{rec['id']}/solutions:batch",
                        json={"configs": [{"config": {}}, {"config": edit}]})
        assert r.status_code == 422, r.text
        assert strict(r)["error"]["details"][0]["field"] == f"configs[1].{key}"
    assert strict(client.get("/api/v1/jobs"))["total"] == n_jobs  # no job was queued


def test_57_volts_refused_at_upload_naming_line_and_channel(client: TestClient,
                                                            api_recordings,
                                                            tmp_path: Path) -> None:
    import shutil

    run = tmp_path / "run"
    shutil.copytree(api_recordings["daq_text"], run)
    lines = (run / "daq.txt").read_text().split("\n")
    tokens = lines[2000].split()
    tokens[0] = "57.0"
    lines[2000] = " ".join(tokens)
    (run / "daq.txt").write_text("\n".join(lines))
    r = client.post("/api/v1/recordings", files=folder_files(run))
    assert r.status_code == 422, r.text
    err = strict(r)["error"]
    assert err["code"] == "input_format"
    d = err["details"][0]
    assert (d["file"], d["line"], d["field"]) == ("daq.txt", 2001, "acc_x")
    assert "57" in err["message"] and "daq_range_v" in err["message"]
