"""The binary series body (Accept: application/vnd.fieldrun.series) carries the same window as
the JSON one: same rows, t_gps_s exact, the other columns equal at float32 precision, NaN where
JSON says null."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from backend_testutil import folder_files
from fastapi.testclient import TestClient

from backend.config import Settings
from backend.db import Database
from backend.jobs.tasks import execute
from backend.series_view import SERIES_MEDIA_TYPE, from_binary, wants_binary


@pytest.fixture
def solved(client: TestClient, settings: Settings, db: Database, sim_dir: Path) -> dict:
    rec = client.post("/api/v1/recordings", files=folder_files(sim_dir)).json()
    assert execute(db, settings, rec["job"]["id"]) == "succeeded"
    sol = client.post(f"/api/v1/recordings/{rec['id']}/solutions",
                      json={"name": "b", "config": {}}).json()
    assert execute(db, settings, sol["job"]["id"]) == "succeeded"
    return {"rec": rec, "sol": sol}


def _same(js: dict, body: bytes) -> None:
    w = from_binary(body)
    assert w.n_total == js["n_total"] and w.decimated == js["decimated"]
    assert w.t_gps_s.tolist() == js["t_gps_s"]  # float64: exact
    assert sorted(w.fields) == sorted(js["fields"])
    for name, vals in js["fields"].items():
        want = np.array([np.nan if v is None else v for v in vals], dtype=np.float64)
        got = w.fields[name]
        assert got.shape == want.shape
        assert np.array_equal(np.isnan(got), np.isnan(want)), name
        ok = ~np.isnan(want)
        assert np.array_equal(got[ok], want[ok].astype(np.float32).astype(np.float64)), name


@pytest.mark.parametrize("table,fields", [
    ("series", "fused_north_m,fused_east_m,sd_heading_deg,err_horizontal_m"),
    ("gps", "north_m,heading_deg"),
    ("innovations", None),
])
def test_binary_equals_json(client: TestClient, solved: dict, table: str,
                            fields: str | None) -> None:
    sid = solved["sol"]["id"]
    full = client.get(f"/api/v1/solutions/{sid}/{table}", params={"max_points": 10}).json()
    t_mid = full["t_gps_s"][len(full["t_gps_s"]) // 2]
    for params in ({"max_points": 600}, {"max_points": 300, "t0": t_mid, "t1": t_mid + 60}):
        if fields:
            params["fields"] = fields
        js = client.get(f"/api/v1/solutions/{sid}/{table}", params=params)
        assert js.headers["content-type"].startswith("application/json")
        b = client.get(f"/api/v1/solutions/{sid}/{table}", params=params,
                       headers={"Accept": SERIES_MEDIA_TYPE})
        assert b.status_code == 200, b.text
        assert b.headers["content-type"] == SERIES_MEDIA_TYPE
        assert "accept" in b.headers["vary"].lower()
        _same(js.json(), b.content)
        assert len(b.content) < len(js.content)


def test_binary_recording_series_and_errors(client: TestClient, solved: dict) -> None:
    rid = solved["rec"]["id"]
    names = client.get(f"/api/v1/recordings/{rid}").json()["series"]
    name = names[0]
    cols = client.get(f"/api/v1/recordings/{rid}/series/{name}/columns").json()["columns"]
    params = {"max_points": 500, "fields": ",".join(c for c in cols[:4] if c != "t_gps_s")}
    js = client.get(f"/api/v1/recordings/{rid}/series/{name}", params=params).json()
    b = client.get(f"/api/v1/recordings/{rid}/series/{name}", params=params,
                   headers={"Accept": SERIES_MEDIA_TYPE})
    _same(js, b.content)
    # an unknown column is the same 422 envelope (JSON) whatever the Accept header
    bad = client.get(f"/api/v1/solutions/{solved['sol']['id']}/series",
                     params={"fields": "nope"}, headers={"Accept": SERIES_MEDIA_TYPE})
    assert bad.status_code == 422 and "nope" in bad.json()["error"]["message"]


def test_accept_negotiation() -> None:
    assert wants_binary(SERIES_MEDIA_TYPE)
    assert wants_binary(f"application/json;q=0.5, {SERIES_MEDIA_TYPE}")
    assert not wants_binary(f"{SERIES_MEDIA_TYPE};q=0")
    assert not wants_binary("application/json")
    assert not wants_binary(None)
