"""Sweeps and autotuning through the API and the job (fusion.tuning on the cached
preprocessed recording), on the simulated recording with truth."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from backend_testutil import folder_files
from fastapi.testclient import TestClient
from sqlalchemy import select

from backend.config import Settings
from backend.db import Database
from backend.jobs.tasks import execute
from backend.models import Job

API = "/api/v1"
GRID = {"noise.q_position_m": [0.1, 1.0], "update.every_s": [1, 4]}


def _ready_recording(client: TestClient, db: Database, settings: Settings,
                     sim_dir: Path) -> str:
    r = client.post(f"{API}/recordings", files=folder_files(sim_dir))
    assert r.status_code == 201, r.text
    assert execute(db, settings, r.json()["job"]["id"]) == "succeeded"
    return str(r.json()["id"])


def test_grid_sweep_through_the_job(client: TestClient, db: Database, settings: Settings,
                                    sim_dir: Path) -> None:
    rec_id = _ready_recording(client, db, settings, sim_dir)
    r = client.post(f"{API}/recordings/{rec_id}/sweeps",
                    json={"name": "q x rate", "sweep": {"grid": GRID}})
    assert r.status_code == 202, r.text
    sw = r.json()
    assert sw["kind"] == "sweep" and sw["status"] == "queued" and sw["n_runs"] == 4
    assert sw["job"]["kind"] == "sweep" and sw["job"]["target_id"] == sw["id"]
    assert sw["result"] is None
    assert execute(db, settings, sw["job"]["id"]) == "succeeded"

    got = client.get(f"{API}/sweeps/{sw['id']}").json()
    assert got["status"] == "succeeded" and got["job"]["progress"] == 1.0
    res = got["result"]
    assert res["kind"] == "grid" and res["params"] == list(GRID) and res["n_failed"] == 0
    assert res["reference"] == "truth"  # the simulated recording carries truth.csv
    rows = res["rows"]
    assert [r["values"] for r in rows] == [
        {"noise.q_position_m": q, "update.every_s": e} for q in GRID["noise.q_position_m"]
        for e in GRID["update.every_s"]]
    for row in rows:
        for k in ("horizontal_rms_m", "heading_rms_deg", "nis_mean_over_dof", "log_likelihood"):
            assert math.isfinite(row["metrics"][k]), (row["values"], k)
        assert row["config"]["noise"]["q_position_m"] == row["values"]["noise.q_position_m"]
        assert row["config"]["update"] == {"every_s": row["values"]["update.every_s"]}
    # the summary names the best row; the list shows the summary, not the result
    best_i = min(range(4), key=lambda i: rows[i]["metrics"]["horizontal_rms_m"])
    assert got["summary"]["best"]["horizontal_rms_m"]["index"] == best_i
    page = client.get(f"{API}/sweeps", params={"recording_id": rec_id}).json()
    assert page["total"] == 1 and page["items"][0]["id"] == sw["id"]
    assert page["items"][0]["result"] is None and page["items"][0]["summary"]["n_runs"] == 4

    # the best row as a regular solution: the same RMS as the sweep's row
    r = client.post(f"{API}/sweeps/{sw['id']}/solutions", json={"rows": [best_i]})
    assert r.status_code == 202, r.text
    (sol,) = r.json()["items"]
    assert sol["config"] == rows[best_i]["config"]
    assert execute(db, settings, sol["job"]["id"]) == "succeeded"
    sol = client.get(f"{API}/solutions/{sol['id']}").json()
    assert abs(sol["metrics"]["horizontal_rms_m"]
               - rows[best_i]["metrics"]["horizontal_rms_m"]) < 1e-9
    r = client.post(f"{API}/sweeps/{sw['id']}/solutions", json={"rows": [4]})
    assert r.status_code == 422 and r.json()["error"]["details"][0]["field"] == "rows"

    # delete: the sweep and its job are gone, the solution stays
    assert client.delete(f"{API}/sweeps/{sw['id']}").status_code == 204
    assert client.get(f"{API}/sweeps/{sw['id']}").status_code == 404
    with db.session() as s:
        assert s.scalar(select(Job.id).where(Job.target_id == sw["id"])) is None
    assert client.get(f"{API}/solutions/{sol['id']}").status_code == 200


@pytest.mark.parametrize(("sweep", "field"), [
    ({"grid": {"noise.q_foo": [1, 2]}}, "sweep.grid.noise.q_foo"),
    ({"grid": {"noise.q_position_m": [1.0, -1.0]}}, "sweep.grid.noise.q_position_m"),
    ({"random": {"noise.q_position_m": {"log_uniform": [0.1, 1]}}}, "sweep.n"),
    ({"grid": {"noise.q_position_m": list(range(1, 30)), "update.every_s": list(range(1, 30))}},
     "sweep.grid"),
    ({"base": {"noise": {"q_bar": 1}}, "grid": {"update.every_s": [1]}}, "sweep.base.noise.q_bar"),
])
def test_bad_sweep_is_422_naming_the_key(client: TestClient, db: Database, settings: Settings,
                                         sim_dir: Path, sweep: dict, field: str) -> None:
    rec_id = _ready_recording(client, db, settings, sim_dir)
    r = client.post(f"{API}/recordings/{rec_id}/sweeps", json={"sweep": sweep})
    assert r.status_code == 422, r.text
    e = r.json()["error"]
    assert e["code"] == "config_error" and e["details"][0]["field"] == field, e
    assert client.get(f"{API}/sweeps").json()["total"] == 0


def test_sweep_needs_a_ready_recording(client: TestClient, sim_dir: Path) -> None:
    r = client.post(f"{API}/recordings", files=folder_files(sim_dir))
    rec_id = r.json()["id"]  # not processed: pending
    r = client.post(f"{API}/recordings/{rec_id}/sweeps", json={"sweep": {"grid": GRID}})
    assert r.status_code == 409 and r.json()["error"]["code"] == "conflict"
    r = client.post(f"{API}/recordings/{rec_id}/autotune", json={})
    assert r.status_code == 409
    r = client.post(f"{API}/recordings/nope/sweeps", json={"sweep": {"grid": GRID}})
    assert r.status_code == 404


def test_autotune_through_the_job(client: TestClient, db: Database, settings: Settings,
                                  sim_dir: Path) -> None:
    rec_id = _ready_recording(client, db, settings, sim_dir)
    params = ["noise.q_position_m", "noise.q_velocity_m_s"]
    r = client.post(f"{API}/recordings/{rec_id}/autotune",
                    json={"name": "q", "params": params, "max_evaluations": 12,
                          "bounds": {"noise.q_position_m": [1e-3, 50.0]}})
    assert r.status_code == 202, r.text
    at = r.json()
    assert at["kind"] == "autotune" and at["spec"]["params"] == params
    assert at["spec"]["base"]["noise"]["q_position_m"] == 5.0  # the defaults, normalised
    assert execute(db, settings, at["job"]["id"]) == "succeeded"
    got = client.get(f"{API}/sweeps/{at['id']}").json()
    res = got["result"]
    assert got["status"] == "succeeded" and res["params"] == params
    assert res["values_before"] == {"noise.q_position_m": 5.0, "noise.q_velocity_m_s": 2.0}
    assert set(res["values"]) == set(params)
    assert 1e-3 <= res["values"]["noise.q_position_m"] <= 50.0
    assert res["bounds"]["noise.q_position_m"] == [1e-3, 50.0]
    # the best evaluation is kept: never below the base's likelihood
    assert res["log_likelihood_after"] >= res["log_likelihood_before"]
    assert res["log_likelihood_after"] == max(t["log_likelihood"] for t in res["trace"]
                                              if t["log_likelihood"] is not None)
    assert 2 <= res["n_evaluations"] == len(res["trace"]) <= 12 + 3
    for k in ("horizontal_rms_m", "log_likelihood"):
        assert math.isfinite(res["metrics_before"][k]) and math.isfinite(res["metrics_after"][k])
    assert res["likelihood"] == "full"  # paper_lkf: the exact log det S (metrics: diagonal)
    assert got["summary"]["values"] == res["values"]
    assert res["config"]["noise"]["q_position_m"] == pytest.approx(
        res["values"]["noise.q_position_m"])
    # the tuned configuration as a solution (row 1)
    r = client.post(f"{API}/sweeps/{at['id']}/solutions", json={})
    assert r.status_code == 202, r.text
    assert r.json()["items"][0]["config"] == res["config"]


@pytest.mark.parametrize(("body", "field"), [
    ({"params": ["noise.q_nope"]}, "params.noise.q_nope"),
    ({"params": ["update.all_epochs"]}, "params.update.all_epochs"),
    ({"params": ["noise.q_position_m"], "bounds": {"noise.r_position_m": [1e-3, 1.0]}},
     "bounds.noise.r_position_m"),
    ({"params": ["noise.q_position_m"], "bounds": {"noise.q_position_m": [2.0, 1.0]}},
     "bounds.noise.q_position_m"),
    ({"base": {"model": "augmented"}, "params": ["noise.q_position_m"]},
     "params.noise.q_position_m"),
    ({"base": {"noise": {"q_bar": 1}}}, "base.noise.q_bar"),
])
def test_bad_autotune_is_422_naming_the_key(client: TestClient, db: Database,
                                            settings: Settings, sim_dir: Path, body: dict,
                                            field: str) -> None:
    rec_id = _ready_recording(client, db, settings, sim_dir)
    r = client.post(f"{API}/recordings/{rec_id}/autotune", json=body)
    assert r.status_code == 422, r.text
    e = r.json()["error"]
    assert e["code"] == "config_error" and e["details"][0]["field"] == field, e


def test_cancel_a_queued_sweep(client: TestClient, db: Database, settings: Settings,
                               sim_dir: Path) -> None:
    rec_id = _ready_recording(client, db, settings, sim_dir)
    sw = client.post(f"{API}/recordings/{rec_id}/sweeps", json={"sweep": {"grid": GRID}}).json()
    r = client.post(f"{API}/jobs/{sw['job']['id']}/cancel")
    assert r.status_code in (200, 202), r.text
    got = client.get(f"{API}/sweeps/{sw['id']}").json()
    assert got["status"] == "cancelled" and got["result"] is None
    assert execute(db, settings, sw["job"]["id"]) == "not_queued"
    r = client.post(f"{API}/sweeps/{sw['id']}/solutions", json={"rows": [0]})
    assert r.status_code == 409


def test_cancel_requested_while_running(db: Database, settings: Settings, client: TestClient,
                                        sim_dir: Path) -> None:
    from backend.jobs import state
    from backend.jobs.tasks import run_claimed

    rec_id = _ready_recording(client, db, settings, sim_dir)
    sw = client.post(f"{API}/recordings/{rec_id}/sweeps", json={"sweep": {"grid": GRID}}).json()
    job_id = sw["job"]["id"]
    assert state.claim(db, job_id, "w-test")
    state.cancel(db, job_id)  # running: cancel_requested, seen at the first progress report
    assert run_claimed(db, settings, job_id, "w-test") == "cancelled"
    got = client.get(f"{API}/sweeps/{sw['id']}").json()
    assert got["status"] == "cancelled" and got["result"] is None and got["summary"] is None


def test_team_read_share_of_the_recording(settings: Settings, db: Database,
                                          sim_dir: Path) -> None:
    """B in a team with a read share of A's recording sees A's sweep but cannot delete it or
    queue solutions from it; without the share B gets 404 (test_access_matrix covers more)."""
    from test_access_matrix import ADMIN, PW, accounts_settings, bearer, login, new_token

    s = accounts_settings(settings)
    from backend.main import create_app

    with TestClient(create_app(s, db)) as c:
        csrf = login(c, *ADMIN)
        for email in ("a@example.org", "b@example.org"):
            assert c.post(f"{API}/auth/users", json={"email": email, "password": PW},
                          headers={"X-CSRF-Token": csrf}).status_code == 201
        c.cookies.clear()
        a = bearer(new_token(c, "a@example.org", PW))
        b = bearer(new_token(c, "b@example.org", PW))
        rec = c.post(f"{API}/recordings", files=folder_files(sim_dir), headers=a).json()
        assert execute(db, s, rec["job"]["id"]) == "succeeded"
        sw = c.post(f"{API}/recordings/{rec['id']}/sweeps",
                    json={"sweep": {"grid": {"update.every_s": [2]}}}, headers=a).json()
        assert c.get(f"{API}/sweeps/{sw['id']}", headers=b).status_code == 404
        assert c.get(f"{API}/sweeps", headers=b).json()["total"] == 0
        team = c.post(f"{API}/teams", json={"name": "t"}, headers=a).json()["id"]
        inv = c.post(f"{API}/teams/{team}/invitations", json={"email": "b@example.org"},
                     headers=a).json()["id"]
        assert c.post(f"{API}/invitations/{inv}/accept", headers=b).status_code == 200
        assert c.post(f"{API}/recordings/{rec['id']}/shares",
                      json={"team_id": team, "permission": "read"},
                      headers=a).status_code == 201
        assert c.get(f"{API}/sweeps/{sw['id']}", headers=b).status_code == 200
        assert c.get(f"{API}/sweeps", headers=b).json()["total"] == 1
        assert execute(db, s, sw["job"]["id"]) == "succeeded"
        r = c.post(f"{API}/sweeps/{sw['id']}/solutions", json={"rows": [0]}, headers=b)
        assert r.status_code == 403, r.text
        r = c.delete(f"{API}/sweeps/{sw['id']}", headers=b)
        assert r.status_code == 403, r.text
        assert c.delete(f"{API}/sweeps/{sw['id']}", headers=a).status_code == 204
