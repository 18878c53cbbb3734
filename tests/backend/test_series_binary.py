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
from backend.series_view import (
    SERIES_BATCH_MEDIA_TYPE,
    SERIES_MEDIA_TYPE,
    from_binary,
    from_binary_batch,
    to_binary,
    wants_binary,
)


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


def test_batch_gives_each_window_as_its_get(client: TestClient, solved: dict) -> None:
    """One POST of several windows (tables, columns, widths, ranges) gives, in request order,
    exactly what each GET gives: as JSON and as the binary batch body."""
    sid = solved["sol"]["id"]
    t = client.get(f"/api/v1/solutions/{sid}/series", params={"max_points": 10}).json()["t_gps_s"]
    t_mid = t[len(t) // 2]
    items = [
        {"table": "series", "fields": ["fused_north_m", "sd_heading_deg"], "max_points": 400},
        {"table": "gps", "fields": ["north_m"], "max_points": 90, "t0": t_mid, "t1": t_mid + 60},
        {"table": "innovations", "max_points": 50},
        {"table": "series", "fields": ["err_horizontal_m"], "max_points": 300,
         "t0": t_mid - 30, "t1": t_mid + 30},
    ]
    gets = []
    for it in items:
        params = {k: (",".join(v) if k == "fields" else v) for k, v in it.items() if k != "table"}
        gets.append(client.get(f"/api/v1/solutions/{sid}/{it['table']}", params=params).json())
    js = client.post(f"/api/v1/solutions/{sid}/series:batch", json={"items": items})
    assert js.status_code == 200, js.text
    assert js.json()["items"] == gets
    b = client.post(f"/api/v1/solutions/{sid}/series:batch", json={"items": items},
                    headers={"Accept": SERIES_BATCH_MEDIA_TYPE})
    assert b.status_code == 200 and b.headers["content-type"] == SERIES_BATCH_MEDIA_TYPE
    windows = from_binary_batch(b.content)
    assert len(windows) == len(items)
    for got, want in zip(windows, gets, strict=True):
        _same(want, to_binary(got))
    # every item starts 8-aligned, so a client can view its float64 column in place
    off = 8
    for _ in items:
        assert off % 8 == 0
        (n,) = np.frombuffer(b.content, dtype="<u4", count=1, offset=off)
        off += 8 + int(n) + (-int(n)) % 8
    assert off == len(b.content)


def test_batch_errors_name_the_item(client: TestClient, solved: dict) -> None:
    sid = solved["sol"]["id"]
    url = f"/api/v1/solutions/{sid}/series:batch"
    ok = {"table": "series", "fields": ["fused_north_m"]}
    bad = client.post(url, json={"items": [ok, {"table": "gps", "fields": ["nope"]}]},
                      headers={"Accept": SERIES_BATCH_MEDIA_TYPE})
    assert bad.status_code == 422
    body = bad.json()["error"]
    assert body["message"].startswith("items[1].fields: unknown column 'nope'"), body
    assert body["details"][0]["field"] == "items[1].fields"
    for payload, where in (({"items": []}, "items"),
                           ({"items": [ok] * 65}, "items"),
                           ({"items": [{"table": "truth"}]}, "items.0.table"),
                           ({"items": [{**ok, "max_points": 1}]}, "items.0.max_points"),
                           ({"items": [{**ok, "colour": "red"}]}, "items.0.colour")):
        r = client.post(url, json=payload)
        assert r.status_code == 422, payload
        assert where in r.text, (where, r.text)
    assert client.post("/api/v1/solutions/nope/series:batch",
                       json={"items": [ok]}).status_code == 404
