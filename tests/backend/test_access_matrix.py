"""Every operation of the OpenAPI document, as user B against user A's objects (AUTH_MODE=accounts):
B gets 404 (no existence leak) where A gets 200; B's lists hold none of A's ids; anonymous
requests get 401; A's read-only token gets 403 on every unsafe method. A new endpoint without a
rule in RULES fails test_rules_cover_every_operation."""

from __future__ import annotations

import json
import re
import secrets
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
from backend_testutil import folder_files
from fastapi.testclient import TestClient

from backend.config import Settings
from backend.db import Database
from backend.jobs.tasks import execute
from backend.main import create_app

API = "/api/v1"
ADMIN = ("admin@example.org", "admin-password-1")
PW = "correct horse battery"

# rule of every operation (method, path template)
#   public  : no sign-in needed, shows no user data
#   link    : the unlisted-link viewer (a random token is 404)
#   admin   : admins only (B is not): 403
#   self    : acts on the caller's own account; A's ids never appear
#   list    : B's page holds none of A's ids, even when filtered by A's ids
#   upload  : B's upload of A's bundle is a new recording of B
#   object  : path parameters are A's objects: B gets 404, A gets 200 (GET)
#   refs    : the body names A's objects: B gets 404
# POSTs that change nothing (a query too large for a URL): read-only credentials may call them,
# and the owner gets 200 like on a GET
READING_POSTS = {("POST", "/solutions/{sol_id}/series:batch")}

RULES: dict[tuple[str, str], str] = {
    ("GET", "/health"): "public",
    ("GET", "/ready"): "public",
    ("GET", "/info"): "public",
    ("GET", "/config/defaults"): "public",
    ("GET", "/formats"): "public",
    ("POST", "/auth/login"): "public",
    ("GET", "/shared/{token}"): "link",
    ("POST", "/auth/logout"): "self",
    ("GET", "/auth/me"): "self",
    ("GET", "/auth/users"): "admin",
    ("POST", "/auth/users"): "admin",
    ("POST", "/auth/users/{user_id}/password-reset"): "admin",
    ("POST", "/auth/password-reset"): "public",
    ("GET", "/auth/users/{user_id}/tokens"): "admin",
    ("DELETE", "/auth/users/{user_id}/tokens"): "admin",
    ("POST", "/auth/password"): "self",
    ("GET", "/auth/tokens"): "list",
    ("POST", "/auth/tokens"): "self",
    ("DELETE", "/auth/tokens/{token_id}"): "object",
    ("GET", "/teams"): "list",
    ("POST", "/teams"): "self",
    ("GET", "/teams/{team_id}"): "object",
    ("DELETE", "/teams/{team_id}"): "object",
    ("POST", "/teams/{team_id}/invitations"): "object",
    ("GET", "/teams/{team_id}/invitations"): "object",
    ("DELETE", "/teams/{team_id}/invitations/{invitation_id}"): "object",
    ("GET", "/invitations"): "list",
    ("POST", "/invitations/{invitation_id}/accept"): "object",
    ("POST", "/invitations/{invitation_id}/decline"): "object",
    ("DELETE", "/teams/{team_id}/members/{user_id}"): "object",
    **{(m, f"/{kind}/{{obj_id}}/{tail}"): "object"
       for kind in ("recordings", "solutions", "comparisons")
       for m, tail in (("GET", "shares"), ("POST", "shares"), ("DELETE", "shares/{share_id}"),
                       ("POST", "links"), ("DELETE", "links/{link_id}"))},
    ("POST", "/recordings"): "upload",
    ("GET", "/recordings"): "list",
    ("GET", "/recordings/{rec_id}"): "object",
    ("PATCH", "/recordings/{rec_id}"): "object",
    ("DELETE", "/recordings/{rec_id}"): "object",
    ("GET", "/recordings/{rec_id}/files/{name}"): "object",
    ("GET", "/recordings/{rec_id}/series/{series}"): "object",
    ("GET", "/recordings/{rec_id}/series/{series}/columns"): "object",
    ("POST", "/recordings/{rec_id}/solutions"): "object",
    ("POST", "/recordings/{rec_id}/solutions:batch"): "object",
    ("GET", "/solutions"): "list",
    ("GET", "/solutions/{sol_id}"): "object",
    ("DELETE", "/solutions/{sol_id}"): "object",
    ("GET", "/solutions/{sol_id}/series"): "object",
    ("POST", "/solutions/{sol_id}/series:batch"): "object",
    ("GET", "/solutions/{sol_id}/gps"): "object",
    ("GET", "/solutions/{sol_id}/innovations"): "object",
    ("GET", "/solutions/{sol_id}/trajectory.csv"): "object",
    ("GET", "/solutions/{sol_id}/series.parquet"): "object",
    ("GET", "/solutions/{sol_id}/series/columns"): "object",
    ("GET", "/solutions/{sol_id}/gps/columns"): "object",
    ("GET", "/solutions/{sol_id}/innovations/columns"): "object",
    ("GET", "/solutions/{sol_id}/trajectory.geojson"): "object",
    ("GET", "/solutions/{sol_id}/trajectory.kml"): "object",
    ("GET", "/solutions/{sol_id}/report.html"): "object",
    ("GET", "/comparisons/{comp_id}/report.html"): "object",
    ("GET", "/comparisons/report.html"): "refs",
    ("GET", "/jobs"): "list",
    ("GET", "/jobs/{job_id}"): "object",
    ("POST", "/jobs/{job_id}/cancel"): "object",
    ("POST", "/jobs/{job_id}/retry"): "object",
    ("GET", "/jobs/{job_id}/events"): "object",
    ("POST", "/comparisons"): "refs",
    ("GET", "/comparisons/{comp_id}"): "object",
    ("POST", "/recordings/{rec_id}/sweeps"): "object",
    ("POST", "/recordings/{rec_id}/autotune"): "object",
    ("GET", "/sweeps"): "list",
    ("GET", "/sweeps/{sweep_id}"): "object",
    ("DELETE", "/sweeps/{sweep_id}"): "object",
    ("POST", "/sweeps/{sweep_id}/solutions"): "object",
}
UNSAFE = {"POST", "PATCH", "PUT", "DELETE"}


def accounts_settings(settings: Settings) -> Settings:
    return settings.model_copy(update={
        "AUTH_MODE": "accounts", "SECRET_KEY": secrets.token_urlsafe(48),
        "ADMIN_EMAIL": ADMIN[0], "ADMIN_PASSWORD": ADMIN[1]})


def login(c: TestClient, email: str, password: str) -> str:
    """Sign in with the cookie; returns the CSRF token (cookies stay in the client)."""
    r = c.post(f"{API}/auth/login", json={"email": email, "password": password})
    assert r.status_code == 200, r.text
    return str(r.json()["csrf_token"])


def new_token(c: TestClient, email: str, password: str, read_only: bool = False) -> str:
    csrf = login(c, email, password)
    r = c.post(f"{API}/auth/tokens", json={"name": "t", "read_only": read_only},
               headers={"X-CSRF-Token": csrf})
    assert r.status_code == 201, r.text
    c.cookies.clear()
    return str(r.json()["token"])


def bearer(tok: str) -> dict[str, str]:
    return {"Authorization": f"Bearer {tok}"}


@dataclass
class World:
    c: TestClient
    a: dict[str, str]  # headers of A (full token)
    b: dict[str, str]
    a_ro: dict[str, str]  # A's read-only token
    b_email: str
    ids: dict[str, str] = field(default_factory=dict)  # A's objects
    b_team: str = ""


def _ok(r: Any, *codes: int) -> Any:
    assert r.status_code in codes, f"{r.request.method} {r.request.url}: {r.status_code} {r.text}"
    return r.json() if r.headers.get("content-type", "").startswith("application/json") else r


@pytest.fixture
def world(settings: Settings, db: Database, sim_dir: Path) -> Iterator[World]:
    s = accounts_settings(settings)
    with TestClient(create_app(s, db)) as c:
        csrf = login(c, *ADMIN)
        for email in ("a@example.org", "b@example.org"):
            _ok(c.post(f"{API}/auth/users", json={"email": email, "password": PW},
                       headers={"X-CSRF-Token": csrf}), 201)
        c.cookies.clear()
        w = World(c=c, a=bearer(new_token(c, "a@example.org", PW)),
                  b=bearer(new_token(c, "b@example.org", PW)),
                  a_ro=bearer(new_token(c, "a@example.org", PW, read_only=True)),
                  b_email="b@example.org")
        ids = w.ids
        rec = _ok(c.post(f"{API}/recordings", files=folder_files(sim_dir), headers=w.a), 201)
        ids["rec"], ids["process_job"] = rec["id"], rec["job"]["id"]
        assert execute(db, s, rec["job"]["id"]) == "succeeded"
        sol = _ok(c.post(f"{API}/recordings/{rec['id']}/solutions",
                         json={"name": "a", "config": {"update": {"every_s": 2}}},
                         headers=w.a), 202)
        ids["sol"], ids["job"] = sol["id"], sol["job"]["id"]
        assert execute(db, s, sol["job"]["id"]) == "succeeded"
        sw = _ok(c.post(f"{API}/recordings/{rec['id']}/sweeps",
                        json={"sweep": {"grid": {"update.every_s": [2, 4]}}}, headers=w.a), 202)
        ids["sweep"], ids["sweep_job"] = sw["id"], sw["job"]["id"]
        ids["comp"] = _ok(c.post(f"{API}/comparisons", json={"solution_ids": [sol["id"]]},
                                 headers=w.a), 201)["id"]
        ids["team"] = _ok(c.post(f"{API}/teams", json={"name": "A's team"}, headers=w.a),
                          201)["id"]
        # A invites someone who is not B (B may neither see, accept nor decline it)
        ids["invitation"] = _ok(c.post(f"{API}/teams/{ids['team']}/invitations",
                                       json={"email": "carol@example.org"}, headers=w.a),
                                202)["id"]
        w.b_team = _ok(c.post(f"{API}/teams", json={"name": "B's team"}, headers=w.b),
                       201)["id"]
        me = _ok(c.get(f"{API}/auth/me", headers=w.a), 200)
        ids["user"] = me["user"]["id"]
        toks = _ok(c.get(f"{API}/auth/tokens", headers=w.a), 200)["items"]
        ids["token"] = toks[0]["id"]
        for kind, key in (("recordings", "rec"), ("solutions", "sol"), ("comparisons", "comp")):
            ids[f"{kind}_share"] = _ok(c.post(f"{API}/{kind}/{ids[key]}/shares",
                                              json={"team_id": ids["team"]}, headers=w.a),
                                       201)["id"]
            link = _ok(c.post(f"{API}/{kind}/{ids[key]}/links", headers=w.a), 201)
            ids[f"{kind}_link"], ids[f"{kind}_link_token"] = link["id"], link["token"]
        yield w


def _url(path: str, ids: dict[str, str]) -> str:
    kind = path.split("/")[1]
    values = {"rec_id": ids["rec"], "sol_id": ids["sol"], "job_id": ids["job"],
              "comp_id": ids["comp"], "sweep_id": ids["sweep"], "team_id": ids["team"],
              "token_id": ids["token"], "invitation_id": ids["invitation"],
              "user_id": ids["user"], "name": "run.json", "series": "imu",
              "obj_id": ids.get({"recordings": "rec", "solutions": "sol",
                                 "comparisons": "comp"}.get(kind, ""), ""),
              "share_id": ids.get(f"{kind}_share", ""), "link_id": ids.get(f"{kind}_link", ""),
              "token": secrets.token_urlsafe(32)}
    out = re.sub(r"\{(\w+)\}", lambda m: values[m.group(1)], path)
    return API + out


def _body(method: str, path: str, w: World) -> dict[str, Any]:
    """A valid body for B's request (so that a 404 is the access rule, not validation)."""
    if path.endswith("/shares") and method == "POST":
        return {"json": {"team_id": w.b_team, "permission": "write"}}
    bodies: dict[str, Any] = {
        "/recordings/{rec_id}": {"name": "renamed by B"},
        "/recordings/{rec_id}/solutions": {},
        "/recordings/{rec_id}/solutions:batch": {"configs": [{}]},
        "/solutions/{sol_id}/series:batch": {"items": [{"table": "series", "max_points": 20}]},
        "/recordings/{rec_id}/sweeps": {"sweep": {"grid": {"update.every_s": [1]}}},
        "/recordings/{rec_id}/autotune": {"max_evaluations": 5},
        "/sweeps/{sweep_id}/solutions": {"rows": [0]},
        "/teams/{team_id}/invitations": {"email": w.b_email},
        "/comparisons": {"solution_ids": [w.ids["sol"]]},
        "/auth/tokens": {"name": "b"},
        "/teams": {"name": "another"},
        "/auth/users": {"email": "c@example.org", "password": PW},
        "/auth/password-reset": {"token": secrets.token_urlsafe(32), "new_password": PW},
        "/auth/password": {"current_password": PW, "new_password": PW},  # B's own, unchanged
        "/auth/login": {"email": "nobody@example.org", "password": "wrong password"},
    }
    if path == "/comparisons/report.html":  # the query names A's solution
        return {"params": {"solution_ids": w.ids["sol"]}}
    return {"json": bodies[path]} if path in bodies and method in UNSAFE else {}


def _operations(app: Any) -> list[tuple[str, str]]:
    ops = []
    for p, item in app.openapi()["paths"].items():
        assert p.startswith(API)
        for m in item:
            ops.append((m.upper(), p[len(API):]))
    return ops


def _snapshot(w: World) -> str:
    c, ids, a = w.c, w.ids, w.a
    docs = [c.get(f"{API}/recordings/{ids['rec']}", headers=a).json(),
            c.get(f"{API}/solutions/{ids['sol']}", headers=a).json(),
            c.get(f"{API}/comparisons/{ids['comp']}", headers=a).json(),
            c.get(f"{API}/teams/{ids['team']}", headers=a).json(),
            c.get(f"{API}/teams/{ids['team']}/invitations", headers=a).json(),
            c.get(f"{API}/jobs/{ids['job']}", headers=a).json(),
            c.get(f"{API}/sweeps/{ids['sweep']}", headers=a).json(),
            [c.get(f"{API}/{k}/{ids[v]}/shares", headers=a).json()
             for k, v in (("recordings", "rec"), ("solutions", "sol"), ("comparisons", "comp"))],
            [{k: t[k] for k in ("id", "revoked_at")}
             for t in c.get(f"{API}/auth/tokens", headers=a).json()["items"]]]
    return json.dumps(docs, sort_keys=True)


def test_rules_cover_every_operation(client: TestClient) -> None:
    ops = set(_operations(client.app))
    assert ops - set(RULES) == set(), "operations without an access rule in RULES"
    assert set(RULES) - ops == set(), "RULES names operations that do not exist"


def test_user_b_cannot_touch_user_a(world: World) -> None:
    w, c, ids = world, world.c, world.ids
    a_secrets = set(ids.values()) | {"a@example.org"}
    before = _snapshot(w)
    checked: dict[str, int] = {}
    for method, path in _operations(c.app):
        rule = RULES[(method, path)]
        url = _url(path, ids)
        kw = _body(method, path, w)
        reads = method == "GET" or (method, path) in READING_POSTS
        if rule == "object" and reads:  # the owner can: B's 404 is the access rule
            r = c.request(method, url, headers=w.a, **kw)
            assert r.status_code == 200, f"A: {method} {path}: {r.status_code} {r.text}"
        r = c.request(method, url, headers=w.b, **kw)
        text = r.text
        if rule in ("object", "refs"):
            assert r.status_code == 404, f"B: {method} {path}: {r.status_code} {text}"
            assert r.json()["error"]["code"] == "not_found"
        elif rule == "admin":
            assert r.status_code == 403, f"B: {method} {path}: {r.status_code}"
        elif rule == "list":
            r = c.request(method, url, headers=w.b,
                          params={"recording_id": ids["rec"]} if path != "/teams" else None)
            assert r.status_code == 200, text
            text = r.text
            if path in ("/solutions", "/jobs", "/sweeps"):  # filtered by A's recording: nothing
                assert r.json()["total"] == 0 and r.json()["items"] == [], text
        elif rule == "self":
            assert r.status_code in (200, 201, 204), f"B: {method} {path}: {text}"
        elif rule == "upload":
            r = c.post(url, files=folder_files_from(c, w), headers=w.b)
            assert r.status_code == 201, r.text  # B's own copy, not A's recording (200)
            assert r.json()["id"] != ids["rec"] and r.json()["n_solutions"] == 0
            text = r.text
        elif rule == "link":
            assert r.status_code == 404
        elif rule == "public":  # a wrong sign-in 401, a wrong reset-link secret 400
            assert r.status_code in (200, 400, 401), f"{method} {path}: {r.status_code} {text}"
        # a 404 may echo the id B asked for
        sent = url + json.dumps(kw.get("json")) + json.dumps(kw.get("params"))
        leaked = [s for s in a_secrets if s in text and s not in sent]
        assert not leaked, f"B: {method} {path} shows A's {leaked}"
        checked[rule] = checked.get(rule, 0) + 1
    assert checked["object"] >= 30 and checked["list"] == 7
    assert _snapshot(w) == before, "B's requests changed A's objects"


def folder_files_from(c: TestClient, w: World) -> list[tuple[str, tuple[str, bytes]]]:
    """A's bundle as B would upload it (every original file, fetched by A)."""
    rec = c.get(f"{API}/recordings/{w.ids['rec']}", headers=w.a).json()
    return [("files", (f["name"], c.get(f"{API}/recordings/{rec['id']}/files/{f['name']}",
                                         headers=w.a).content)) for f in rec["files"]]


def test_anonymous_and_read_only(world: World) -> None:
    w, c = world, world.c
    for method, path in _operations(c.app):
        rule = RULES[(method, path)]
        url = _url(path, w.ids)
        kw = _body(method, path, w)
        r = c.request(method, url, **kw)
        if rule in ("public", "link"):
            assert r.status_code != 401 or path == "/auth/login", f"{method} {path}"
        else:
            assert r.status_code == 401, f"anonymous {method} {path}: {r.status_code}"
            assert r.json()["error"]["code"] == "unauthorized"
        if method in UNSAFE and rule != "public" and (method, path) not in READING_POSTS:
            r = c.request(method, url, headers=w.a_ro, **kw)
            assert r.status_code == 403, f"read-only {method} {path}: {r.status_code}"
        elif rule == "object":
            r = c.request(method, url, headers=w.a_ro, **kw)
            assert r.status_code == 200, f"read-only {method} {path}: {r.status_code}"
