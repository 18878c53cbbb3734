"""Accounts, sessions + CSRF, API tokens, teams and shares, links, the local mode, SECRET_KEY,
security headers, CORS, secrets kept out of logs."""

from __future__ import annotations

import base64
import hashlib
import logging
import secrets
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from backend_testutil import folder_files
from fastapi.testclient import TestClient
from sqlalchemy import func, select
from test_access_matrix import ADMIN, API, PW, accounts_settings, bearer, login, new_token

from backend import auth
from backend.config import Settings
from backend.db import Database
from backend.jobs.tasks import execute
from backend.main import create_app
from backend.models import ApiToken, AuthSession, Share, ShareLink, User


@pytest.fixture
def acc(settings: Settings) -> Settings:
    return accounts_settings(settings)


@pytest.fixture
def ac(acc: Settings, db: Database) -> Iterator[TestClient]:
    """A client of an AUTH_MODE=accounts app with users a@ and b@ (password PW)."""
    with TestClient(create_app(acc, db)) as c:
        csrf = login(c, *ADMIN)
        for email in ("a@example.org", "b@example.org"):
            r = c.post(f"{API}/auth/users", json={"email": email, "password": PW},
                       headers={"X-CSRF-Token": csrf})
            assert r.status_code == 201, r.text
        c.cookies.clear()
        yield c


def reset_link(c: TestClient, admin: dict[str, str], user_id: str) -> str:
    """An administrator's one-time reset link for ``user_id``: its secret."""
    r = c.post(f"{API}/auth/users/{user_id}/password-reset", headers=admin)
    assert r.status_code == 201, r.text
    return str(r.json()["token"])


def complete_reset(c: TestClient, token: str, password: str) -> Any:
    return c.post(f"{API}/auth/password-reset", json={"token": token, "new_password": password})


def join_team(c: TestClient, owner: dict[str, str], member: dict[str, str], team_id: str,
              email: str) -> None:
    """The owner invites ``email``, the member accepts."""
    inv = c.post(f"{API}/teams/{team_id}/invitations", json={"email": email}, headers=owner)
    assert inv.status_code == 202, inv.text
    r = c.post(f"{API}/invitations/{inv.json()['id']}/accept", headers=member)
    assert r.status_code == 200, r.text


def _upload(c: TestClient, headers: dict[str, str], folder: Path) -> dict:
    r = c.post(f"{API}/recordings", files=folder_files(folder), headers=headers)
    assert r.status_code == 201, r.text
    return r.json()


# --- passwords, secrets --------------------------------------------------------------------------

def test_password_hash_is_salted_scrypt() -> None:
    h1, h2 = auth.hash_password("a long password"), auth.hash_password("a long password")
    assert h1 != h2 and h1.startswith("scrypt$16384$8$1$")
    algo, n, r, p, salt, dk = h1.split("$")
    want = hashlib.scrypt(b"a long password", salt=base64.b64decode(salt), n=int(n), r=int(r),
                          p=int(p), dklen=32)
    assert base64.b64decode(dk) == want
    assert auth.verify_password("a long password", h1)
    assert not auth.verify_password("a long passwore", h1)
    assert not auth.verify_password("x", None) and not auth.verify_password("x", "garbage")


@pytest.mark.parametrize("key", ["change-me", "secret", "short-but-random-Xq9", "a" * 64])
def test_weak_secret_key_refused_outside_local_mode(settings: Settings, db: Database,
                                                    key: str) -> None:
    s = settings.model_copy(update={"AUTH_MODE": "accounts", "SECRET_KEY": key})
    with pytest.raises(auth.InsecureConfigError, match="SECRET_KEY"):
        create_app(s, db)
    # the local mode accepts the default
    create_app(settings.model_copy(update={"SECRET_KEY": key}), db)


def test_cli_serve_refuses_default_secret_key(settings: Settings,
                                              monkeypatch: pytest.MonkeyPatch,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    from backend.cli import main

    monkeypatch.setenv("DATABASE_URL", settings.DATABASE_URL)
    monkeypatch.setenv("AUTH_MODE", "accounts")
    monkeypatch.delenv("SECRET_KEY", raising=False)
    assert main(["serve"]) == 2
    assert "SECRET_KEY" in capsys.readouterr().err


# --- local mode ----------------------------------------------------------------------------------

def test_local_mode_is_single_user_and_says_so(settings: Settings, db: Database,
                                               caplog: pytest.LogCaptureFixture) -> None:
    with caplog.at_level(logging.INFO), TestClient(create_app(settings, db)) as c:
        assert c.get(f"{API}/info").json()["mode"] == "local single-user"
        me = c.get(f"{API}/auth/me").json()
        assert me["mode"] == "local" and me["via"] == "local"
        assert me["user"]["email"] == auth.LOCAL_EMAIL
        r = c.post(f"{API}/auth/login", json={"email": "a@b.c", "password": "x" * 12})
        assert r.status_code == 409 and "AUTH_MODE=local" in r.json()["error"]["message"]
        # Authorization headers are ignored: everything acts as the local user
        assert c.get(f"{API}/recordings", headers=bearer("nonsense")).status_code == 200
    assert "AUTH_MODE=local" in caplog.text and "without sign-in" in caplog.text


# --- sessions, CSRF ------------------------------------------------------------------------

def test_login_cookie_csrf_logout(ac: TestClient, db: Database) -> None:
    assert ac.get(f"{API}/auth/me").status_code == 401
    assert ac.post(f"{API}/auth/login",
                   json={"email": "a@example.org", "password": "wrong password"}
                   ).status_code == 401
    r = ac.post(f"{API}/auth/login", json={"email": "A@Example.org ", "password": PW})
    assert r.status_code == 200
    cookies = r.headers.get_list("set-cookie")
    sess = next(x for x in cookies if x.startswith(f"{auth.SESSION_COOKIE}="))
    csrf_c = next(x for x in cookies if x.startswith(f"{auth.CSRF_COOKIE}="))
    assert "HttpOnly" in sess and "samesite=lax" in sess.lower() and "Secure" not in sess
    assert "HttpOnly" not in csrf_c and "samesite=lax" in csrf_c.lower()
    csrf = r.json()["csrf_token"]
    assert ac.cookies[auth.CSRF_COOKIE] == csrf
    secret = ac.cookies[auth.SESSION_COOKIE]
    with db.session() as s:  # the session secret is stored only as its sha256
        hashes = set(s.scalars(select(AuthSession.token_sha256)))
    assert hashlib.sha256(secret.encode()).hexdigest() in hashes and secret not in hashes
    me = ac.get(f"{API}/auth/me").json()
    assert me["via"] == "session" and me["user"]["email"] == "a@example.org"
    # unsafe methods with the cookie need the double-submit header
    assert ac.post(f"{API}/teams", json={"name": "t"}).status_code == 403
    assert ac.post(f"{API}/teams", json={"name": "t"},
                   headers={"X-CSRF-Token": "0" * 64}).status_code == 403
    ok = ac.post(f"{API}/teams", json={"name": "t"}, headers={"X-CSRF-Token": csrf})
    assert ok.status_code == 201
    assert ac.post(f"{API}/auth/logout").status_code == 403
    assert ac.post(f"{API}/auth/logout", headers={"X-CSRF-Token": csrf}).status_code == 204
    # the old cookie no longer works even when replayed
    ac.cookies.set(auth.SESSION_COOKIE, secret)
    assert ac.get(f"{API}/auth/me").status_code == 401


def test_secure_cookie_and_hsts_when_configured(acc: Settings, db: Database) -> None:
    s = acc.model_copy(update={"COOKIE_SECURE": True})
    with TestClient(create_app(s, db), base_url="https://testserver") as c:
        r = c.post(f"{API}/auth/login", json={"email": ADMIN[0], "password": ADMIN[1]})
        assert all("Secure" in x for x in r.headers.get_list("set-cookie"))
        assert r.headers["Strict-Transport-Security"].startswith("max-age=")


class FakeClock:
    """A monotonic clock the test moves by hand (the throttles' waits without sleeping)."""

    def __init__(self) -> None:
        self.t = 1000.0

    def __call__(self) -> float:
        return self.t


def _throttled_app(ac: TestClient) -> FakeClock:
    clock = FakeClock()
    ac.app.state.login_limiter = auth.SignInThrottle(clock)  # type: ignore[attr-defined]
    ac.app.state.password_limiter = auth.Throttle(  # type: ignore[attr-defined]
        auth.PASSWORD_CHANGE, clock)
    return clock


def _sign_in(c: TestClient, email: str, password: str) -> tuple[int, str | None]:
    r = c.post(f"{API}/auth/login", json={"email": email, "password": password})
    return r.status_code, r.headers.get("Retry-After")


def test_backoff_is_exponential_bounded_and_forgotten() -> None:
    clock = FakeClock()
    t = auth.Throttle(auth.Backoff(free=5, base_s=1.0, cap_s=60.0, window_s=900.0), clock)
    waits = []
    for _ in range(14):
        waits.append(t.wait_s(("k",)))
        t.failed(("k",))
    waits.append(t.wait_s(("k",)))
    assert waits == [0, 0, 0, 0, 0, 1, 2, 4, 8, 16, 32, 60, 60, 60, 60]
    clock.t += 60
    assert t.wait_s(("k",)) == 0 and t.wait_s(("other",)) == 0
    clock.t += 900
    assert t.failures(("k",)) == 0  # the window is over: all forgotten


def test_failures_against_an_account_do_not_lock_its_owner_out(ac: TestClient) -> None:
    clock = _throttled_app(ac)
    owner = TestClient(ac.app, client=("192.0.2.10", 40000))
    assert _sign_in(owner, "b@example.org", PW)[0] == 200  # the owner's device cookie
    assert auth.DEVICE_COOKIE in owner.cookies
    owner.cookies.delete(auth.SESSION_COOKIE)
    attacker = TestClient(ac.app, client=("198.51.100.7", 40000))
    statuses, waits = [], []
    for _ in range(30):  # 30 wrong passwords, each sent as soon as the server allows it
        code, retry = _sign_in(attacker, "b@example.org", "nope" * 3)
        statuses.append(code)
        if code == 429:
            waits.append(int(retry or 0))
            clock.t += int(retry or 0)
            code, _ = _sign_in(attacker, "b@example.org", "nope" * 3)
            assert code == 401
    assert statuses[:5] == [401] * 5 and set(statuses[5:]) == {429}
    assert waits[:7] == [1, 2, 4, 8, 16, 32, 60] and max(waits) == 60  # bounded back-off
    # a client that never signed in to b@ waits at most a minute ...
    fresh = TestClient(ac.app, client=("203.0.113.5", 40000))
    code, retry = _sign_in(fresh, "b@example.org", PW)
    assert code == 429 and 0 < int(retry or 0) <= 60
    # ... while the owner's client (device cookie of an earlier sign-in) signs in at once
    assert _sign_in(owner, "b@example.org", PW)[0] == 200
    clock.t += int(retry or 0)
    assert _sign_in(fresh, "b@example.org", PW)[0] == 200
    # other accounts were never affected
    assert _sign_in(TestClient(ac.app, client=("203.0.113.6", 1)), "a@example.org", PW)[0] == 200


def test_spraying_many_accounts_from_one_address_is_slowed(ac: TestClient) -> None:
    _throttled_app(ac)
    sprayer = TestClient(ac.app, client=("198.51.100.8", 40000))
    codes = [_sign_in(sprayer, f"user{i}@example.org", "nope" * 3)[0] for i in range(30)]
    assert codes[:auth.SIGNIN_IP.free] == [401] * auth.SIGNIN_IP.free
    assert set(codes[auth.SIGNIN_IP.free:]) == {429}
    # another address is not affected
    assert _sign_in(TestClient(ac.app, client=("198.51.100.9", 1)), "a@example.org",
                    PW)[0] == 200


def test_admin_reset_clears_the_account_throttle(ac: TestClient) -> None:
    _throttled_app(ac)
    attacker = TestClient(ac.app, client=("198.51.100.7", 40000))
    for _ in range(6):
        _sign_in(attacker, "b@example.org", "nope" * 3)
    fresh = TestClient(ac.app, client=("203.0.113.5", 40000))
    assert _sign_in(fresh, "b@example.org", PW)[0] == 429
    admin = TestClient(ac.app, client=("192.0.2.1", 40000))
    csrf = login(admin, *ADMIN)
    b_id = next(u["id"] for u in admin.get(f"{API}/auth/users").json()["items"]
                if u["email"] == "b@example.org")
    token = reset_link(admin, {"X-CSRF-Token": csrf}, b_id)
    assert _sign_in(fresh, "b@example.org", PW)[0] == 429  # asking for a link changes nothing
    user = TestClient(ac.app, client=("203.0.113.77", 40000))
    assert complete_reset(user, token, "b new password 1").status_code == 200
    assert _sign_in(fresh, "b@example.org", "b new password 1")[0] == 200


def test_password_change_failures_are_counted_apart_from_sign_in(ac: TestClient) -> None:
    clock = _throttled_app(ac)
    a = TestClient(ac.app, client=("192.0.2.20", 40000))
    h = {"X-CSRF-Token": login(a, "a@example.org", PW)}
    wrong = {"current_password": "not it at all", "new_password": "a new password 1"}
    codes = [a.post(f"{API}/auth/password", json=wrong, headers=h).status_code
             for _ in range(auth.PASSWORD_CHANGE.free + 1)]
    assert codes == [422] * auth.PASSWORD_CHANGE.free + [429]
    r = a.post(f"{API}/auth/password", json={**wrong, "current_password": PW}, headers=h)
    assert r.status_code == 429 and r.headers["Retry-After"] == "1"
    # sign-in of the same account, from a new client and address, is not affected
    assert _sign_in(TestClient(ac.app, client=("203.0.113.9", 1)), "a@example.org", PW)[0] == 200
    # and failed sign-ins do not count against password changes
    for _ in range(5):
        _sign_in(TestClient(ac.app, client=("203.0.113.10", 1)), "a@example.org", "nope" * 3)
    clock.t += 1
    r = a.post(f"{API}/auth/password", json={**wrong, "current_password": PW}, headers=h)
    assert r.status_code == 200, r.text


def test_stale_credentials_are_ignored_on_public_endpoints(ac: TestClient) -> None:
    a = new_token(ac, "a@example.org", PW)
    tok_id = ac.get(f"{API}/auth/tokens", headers=bearer(a)).json()["items"][0]["id"]
    assert ac.delete(f"{API}/auth/tokens/{tok_id}", headers=bearer(a)).status_code == 204
    stale = [bearer(a), bearer("garbage"), {"Authorization": "Basic abc"},
             {auth.SHARE_HEADER: "revoked-or-never-issued"}]
    for h in stale:
        for path in ("/health", "/info", "/config/defaults"):
            r = ac.get(f"{API}{path}", headers=h)
            assert r.status_code == 200, (path, h, r.text)
        # sign-in works with a stale credential sent along
        r = ac.post(f"{API}/auth/login", json={"email": "b@example.org", "password": PW},
                    headers=h)
        assert r.status_code == 200, (h, r.text)
        ac.cookies.clear()
        # a protected endpoint still refuses them
        assert ac.get(f"{API}/recordings", headers=h).status_code in (401, 404)


# --- users, tokens -------------------------------------------------------------------------------

def test_users_admin_only_and_bootstrap_once(ac: TestClient, acc: Settings,
                                             db: Database) -> None:
    tb = bearer(new_token(ac, "b@example.org", PW))
    assert ac.post(f"{API}/auth/users", json={"email": "c@example.org", "password": PW},
                   headers=tb).status_code == 403
    ta = bearer(new_token(ac, *ADMIN))
    users = ac.get(f"{API}/auth/users", headers=ta).json()["items"]
    assert [u["email"] for u in users] == [ADMIN[0], "a@example.org", "b@example.org"]
    assert ac.post(f"{API}/auth/users", json={"email": "a@example.org", "password": PW},
                   headers=ta).status_code == 409
    r = ac.post(f"{API}/auth/users", json={"email": "c@example.org", "password": "short"},
                headers=ta)
    assert r.status_code == 422 and "password" in r.json()["error"]["message"]
    # a second start with other ADMIN_* values creates no second admin
    create_app(acc.model_copy(update={"ADMIN_EMAIL": "evil@example.org"}), db)
    with db.session() as s:
        assert s.scalar(select(User).where(User.email == "evil@example.org")) is None


def test_tokens_hashed_listed_read_only_revoked(ac: TestClient, db: Database) -> None:
    full = new_token(ac, "a@example.org", PW)
    ro = new_token(ac, "a@example.org", PW, read_only=True)
    with db.session() as s:
        rows = s.scalars(select(ApiToken)).all()
        stored = {r.token_sha256 for r in rows}
    assert hashlib.sha256(full.encode()).hexdigest() in stored and full not in stored
    listed = ac.get(f"{API}/auth/tokens", headers=bearer(full))
    assert full not in listed.text and ro not in listed.text
    items = listed.json()["items"]
    assert [t["read_only"] for t in items] == [False, True] and "token" not in items[0]
    assert ac.get(f"{API}/auth/me", headers=bearer(ro)).json()["read_only"] is True
    assert ac.get(f"{API}/recordings", headers=bearer(ro)).status_code == 200
    assert ac.post(f"{API}/teams", json={"name": "x"}, headers=bearer(ro)).status_code == 403
    ro_id = next(t["id"] for t in items if t["read_only"])
    assert ac.delete(f"{API}/auth/tokens/{ro_id}", headers=bearer(full)).status_code == 204
    r = ac.get(f"{API}/recordings", headers=bearer(ro))
    assert r.status_code == 401 and r.json()["error"]["code"] == "unauthorized"
    assert ac.get(f"{API}/recordings", headers=bearer("x" + full)).status_code == 401
    assert ac.get(f"{API}/recordings", headers={"Authorization": "Basic abc"}).status_code == 401


def test_password_change_and_admin_reset(ac: TestClient) -> None:
    tok = bearer(new_token(ac, "a@example.org", PW))
    other = TestClient(ac.app)  # a second browser of A
    login(other, "a@example.org", PW)
    assert other.get(f"{API}/auth/me").status_code == 200
    csrf = login(ac, "a@example.org", PW)
    h = {"X-CSRF-Token": csrf}
    r = ac.post(f"{API}/auth/password", json={"current_password": "not it at all",
                                              "new_password": "a new password 1"}, headers=h)
    assert r.status_code == 422 and r.json()["error"]["details"][0]["field"] == \
        "current_password"
    r = ac.post(f"{API}/auth/password", json={"current_password": PW, "new_password": "short"},
                headers=h)
    assert r.status_code == 422 and r.json()["error"]["details"][0]["field"] == "new_password"
    r = ac.post(f"{API}/auth/password", json={"current_password": PW,
                                              "new_password": "a new password 1"}, headers=h)
    assert r.status_code == 200 and r.json()["sessions_ended"] >= 1
    assert ac.get(f"{API}/auth/me").status_code == 200  # this session stays
    assert other.get(f"{API}/auth/me").status_code == 401  # the other browser is signed out
    assert ac.get(f"{API}/auth/me", headers=tok).status_code == 200  # tokens stay
    ac.cookies.clear()
    assert ac.post(f"{API}/auth/login", json={"email": "a@example.org", "password": PW}
                   ).status_code == 401
    login(ac, "a@example.org", "a new password 1")
    ac.cookies.clear()
    # a forgotten password: the administrator issues a reset link, A sets it back; B (not an
    # admin) may not ask for a link
    a_id = ac.get(f"{API}/auth/me", headers=tok).json()["user"]["id"]
    b_tok = bearer(new_token(ac, "b@example.org", PW))
    assert ac.post(f"{API}/auth/users/{a_id}/password-reset",
                   headers=b_tok).status_code == 403
    admin_csrf = login(ac, *ADMIN)
    token = reset_link(ac, {"X-CSRF-Token": admin_csrf}, a_id)
    assert ac.post(f"{API}/auth/users/nope/password-reset",
                   headers={"X-CSRF-Token": admin_csrf}).status_code == 404
    ac.cookies.clear()
    assert complete_reset(ac, token, PW).status_code == 200
    login(ac, "a@example.org", PW)


def test_password_rule_refuses_weak_and_common_passwords(ac: TestClient) -> None:
    ta = bearer(new_token(ac, *ADMIN))
    weak = {"aaaaaaaaaa": "different characters", "Password123!": "common",
            "1234567890": "common", "qwertyuiopas": "keyboard", "abababababab": "different",
            "carol@example.org": "e-mail", "carol2024!": "e-mail", "short": "10 characters"}
    for pw, why in weak.items():
        r = ac.post(f"{API}/auth/users", json={"email": "carol@example.org", "password": pw},
                    headers=ta)
        assert r.status_code == 422, (pw, r.text)
        assert why in r.json()["error"]["message"] and \
            r.json()["error"]["details"][0]["field"] == "password", (pw, r.text)
    r = ac.post(f"{API}/auth/users", json={"email": "carol@example.org",
                                           "password": "plum orbit 7 lantern"}, headers=ta)
    assert r.status_code == 201
    # the same rule on a change and on an administrator's reset
    h = {"X-CSRF-Token": login(ac, "carol@example.org", "plum orbit 7 lantern")}
    r = ac.post(f"{API}/auth/password", json={"current_password": "plum orbit 7 lantern",
                                              "new_password": "aaaaaaaaaaaa"}, headers=h)
    assert r.status_code == 422 and r.json()["error"]["details"][0]["field"] == "new_password"
    ac.cookies.clear()
    carol = _user_id(ac, ta, "carol@example.org")
    r = complete_reset(ac, reset_link(ac, ta, carol), "password1234")
    assert r.status_code == 422 and r.json()["error"]["details"][0]["field"] == "new_password"


def _user_id(c: TestClient, admin: dict[str, str], email: str) -> str:
    return str(next(u["id"] for u in c.get(f"{API}/auth/users", headers=admin).json()["items"]
                    if u["email"] == email))


def test_reset_revokes_tokens_and_admin_can_revoke_them(ac: TestClient) -> None:
    ta = bearer(new_token(ac, *ADMIN))
    a_id = _user_id(ac, ta, "a@example.org")
    tok = bearer(new_token(ac, "a@example.org", PW))
    r = complete_reset(ac, reset_link(ac, ta, a_id), "a fresh passw0rd")
    assert r.status_code == 200 and r.json()["tokens_revoked"] == 1
    assert ac.get(f"{API}/auth/me", headers=tok).status_code == 401
    # a change of one's own password keeps the tokens (revoked separately)
    t1, t2 = (bearer(new_token(ac, "a@example.org", "a fresh passw0rd")) for _ in range(2))
    h = {"X-CSRF-Token": login(ac, "a@example.org", "a fresh passw0rd")}
    r = ac.post(f"{API}/auth/password", json={"current_password": "a fresh passw0rd",
                                              "new_password": PW}, headers=h)
    assert r.status_code == 200 and r.json()["tokens_revoked"] == 0
    ac.cookies.clear()
    assert ac.get(f"{API}/auth/me", headers=t1).status_code == 200
    # the administrator revokes all of them; nobody else may
    tb = bearer(new_token(ac, "b@example.org", PW))
    assert ac.delete(f"{API}/auth/users/{a_id}/tokens", headers=tb).status_code == 403
    assert ac.delete(f"{API}/auth/users/{a_id}/tokens", headers=t1).status_code == 403
    r = ac.delete(f"{API}/auth/users/{a_id}/tokens", headers=ta)
    assert r.status_code == 200 and r.json() == {"tokens_revoked": 2}
    assert ac.get(f"{API}/auth/me", headers=t1).status_code == 401
    assert ac.get(f"{API}/auth/me", headers=t2).status_code == 401
    assert ac.get(f"{API}/auth/me", headers=tb).status_code == 200  # B's stay
    assert ac.delete(f"{API}/auth/users/nope/tokens", headers=ta).status_code == 404


# --- teams, shares, links ------------------------------------------------------------------------

def test_team_shares_read_then_write_then_revoked(ac: TestClient, sim_dir: Path) -> None:
    a = bearer(new_token(ac, "a@example.org", PW))
    b = bearer(new_token(ac, "b@example.org", PW))
    rec = _upload(ac, a, sim_dir)
    rid = rec["id"]
    team = ac.post(f"{API}/teams", json={"name": "field crew"}, headers=a).json()
    # A cannot share with a team A is not in; B cannot add members to A's team
    bteam = ac.post(f"{API}/teams", json={"name": "b only"}, headers=b).json()
    assert ac.post(f"{API}/recordings/{rid}/shares", json={"team_id": bteam["id"]},
                   headers=a).status_code == 404
    assert ac.post(f"{API}/teams/{team['id']}/invitations", json={"email": "b@example.org"},
                   headers=b).status_code == 404
    join_team(ac, a, b, team["id"], "b@example.org")
    assert len(ac.get(f"{API}/teams/{team['id']}", headers=a).json()["members"]) == 2
    assert ac.get(f"{API}/recordings/{rid}", headers=b).status_code == 404  # not shared yet
    share = ac.post(f"{API}/recordings/{rid}/shares",
                    json={"team_id": team["id"], "permission": "read"}, headers=a).json()
    assert ac.get(f"{API}/recordings/{rid}", headers=b).status_code == 200
    assert [x["id"] for x in ac.get(f"{API}/recordings", headers=b).json()["items"]] == [rid]
    assert ac.patch(f"{API}/recordings/{rid}", json={"name": "x"}, headers=b).status_code == 403
    assert ac.get(f"{API}/recordings/{rid}/shares", headers=b).status_code == 403
    ac.post(f"{API}/recordings/{rid}/shares",
            json={"team_id": team["id"], "permission": "write"}, headers=a)
    assert ac.patch(f"{API}/recordings/{rid}", json={"name": "renamed by B"},
                    headers=b).status_code == 200
    sol = ac.post(f"{API}/recordings/{rid}/solutions", json={}, headers=b)
    assert sol.status_code == 202
    assert ac.get(f"{API}/jobs/{sol.json()['job']['id']}", headers=a).status_code == 200
    assert ac.delete(f"{API}/recordings/{rid}", headers=b).status_code == 403  # owner only
    # B leaves the team: access ends
    b_id = ac.get(f"{API}/auth/me", headers=b).json()["user"]["id"]
    assert ac.delete(f"{API}/teams/{team['id']}/members/{b_id}", headers=b).status_code == 204
    assert ac.get(f"{API}/recordings/{rid}", headers=b).status_code == 404
    assert ac.delete(f"{API}/recordings/{rid}/shares/{share['id']}", headers=a).status_code == 204
    assert ac.get(f"{API}/recordings/{rid}/shares", headers=a).json()["teams"] == []


def test_share_link_read_only_and_revocable(ac: TestClient, db: Database, acc: Settings,
                                            sim_dir: Path) -> None:
    a = bearer(new_token(ac, "a@example.org", PW))
    rec = _upload(ac, a, sim_dir)
    assert execute(db, acc, rec["job"]["id"]) == "succeeded"
    other = ac.post(f"{API}/teams", json={"name": "x"}, headers=a).json()
    link = ac.post(f"{API}/recordings/{rec['id']}/links", headers=a).json()
    tok = link["token"]
    with db.session() as s:  # stored as sha256 only
        assert s.scalar(select(ShareLink.token_sha256)) == hashlib.sha256(tok.encode()).hexdigest()
    assert tok not in ac.get(f"{API}/recordings/{rec['id']}/shares", headers=a).text
    r = ac.get(f"{API}/shared/{tok}")
    assert r.status_code == 200 and r.json()["recording"]["id"] == rec["id"]
    h = {auth.SHARE_HEADER: tok}
    s = ac.get(f"{API}/recordings/{rec['id']}/series/imu", params={"max_points": 50}, headers=h)
    assert s.status_code == 200 and len(s.json()["t_gps_s"]) <= 50
    assert [x["id"] for x in ac.get(f"{API}/recordings", headers=h).json()["items"]] == [rec["id"]]
    assert ac.patch(f"{API}/recordings/{rec['id']}", json={"name": "x"},
                    headers=h).status_code == 403
    assert ac.get(f"{API}/teams/{other['id']}", headers=h).status_code == 401
    assert ac.delete(f"{API}/recordings/{rec['id']}/links/{link['id']}",
                     headers=a).status_code == 204
    assert ac.get(f"{API}/shared/{tok}").status_code == 404
    assert ac.get(f"{API}/recordings/{rec['id']}", headers=h).status_code == 404


def test_read_only_credentials_may_post_the_series_batch(ac: TestClient, db: Database,
                                                         acc: Settings, sim_dir: Path) -> None:
    """The series batch is a POST that changes nothing: a solution's share link and a
    read-only token may call it (they may not call any other POST); the link stays limited to
    its solution."""
    a = bearer(new_token(ac, "a@example.org", PW))
    ro = bearer(new_token(ac, "a@example.org", PW, read_only=True))
    rec = _upload(ac, a, sim_dir)
    assert execute(db, acc, rec["job"]["id"]) == "succeeded"
    sols = [ac.post(f"{API}/recordings/{rec['id']}/solutions", json={}, headers=a).json()
            for _ in range(2)]
    for sol in sols:
        assert execute(db, acc, sol["job"]["id"]) == "succeeded"
    link = {auth.SHARE_HEADER: ac.post(f"{API}/solutions/{sols[0]['id']}/links",
                                       headers=a).json()["token"]}
    body = {"items": [{"table": "series", "fields": ["fused_north_m"], "max_points": 40}]}
    for h in (a, ro, link):
        r = ac.post(f"{API}/solutions/{sols[0]['id']}/series:batch", json=body, headers=h)
        assert r.status_code == 200, r.text
        assert len(r.json()["items"][0]["t_gps_s"]) <= 40
    assert ac.post(f"{API}/solutions/{sols[1]['id']}/series:batch", json=body,
                   headers=link).status_code == 404
    for h in (ro, link):
        assert ac.post(f"{API}/recordings/{rec['id']}/solutions", json={},
                       headers=h).status_code == 403


def test_shares_and_links_go_with_their_object(ac: TestClient, db: Database, acc: Settings,
                                               sim_dir: Path) -> None:
    a = bearer(new_token(ac, "a@example.org", PW))
    rec = _upload(ac, a, sim_dir)
    rid = rec["id"]
    sol = ac.post(f"{API}/recordings/{rid}/solutions", json={}, headers=a).json()
    team = ac.post(f"{API}/teams", json={"name": "t"}, headers=a).json()
    for otype, oid in (("recordings", rid), ("solutions", sol["id"])):
        assert ac.post(f"{API}/{otype}/{oid}/shares", json={"team_id": team["id"]},
                       headers=a).status_code in (200, 201)
        assert ac.post(f"{API}/{otype}/{oid}/links", headers=a).status_code in (200, 201)
    with db.session() as s:
        assert s.scalar(select(func.count()).select_from(Share)) == 2
        assert s.scalar(select(func.count()).select_from(ShareLink)) == 2
    # deleting the solution takes its share and link; deleting the recording the rest
    assert ac.delete(f"{API}/solutions/{sol['id']}", headers=a).status_code == 204
    with db.session() as s:
        assert {x.object_type for x in s.scalars(select(Share))} == {"recording"}
        assert {x.object_type for x in s.scalars(select(ShareLink))} == {"recording"}
    assert ac.delete(f"{API}/recordings/{rid}", headers=a).status_code == 204
    with db.session() as s:
        assert s.scalar(select(func.count()).select_from(Share)) == 0
        assert s.scalar(select(func.count()).select_from(ShareLink)) == 0


def test_comparison_shows_only_what_its_owner_may_read(ac: TestClient, db: Database,
                                                       acc: Settings, sim_dir: Path) -> None:
    a = bearer(new_token(ac, "a@example.org", PW))
    b = bearer(new_token(ac, "b@example.org", PW))
    rec = _upload(ac, a, sim_dir)
    sol = ac.post(f"{API}/recordings/{rec['id']}/solutions", json={}, headers=a).json()
    team = ac.post(f"{API}/teams", json={"name": "t"}, headers=a).json()
    join_team(ac, a, b, team["id"], "b@example.org")
    share = ac.post(f"{API}/solutions/{sol['id']}/shares", json={"team_id": team["id"]},
                    headers=a).json()
    comp = ac.post(f"{API}/comparisons", json={"solution_ids": [sol["id"]]}, headers=b)
    assert comp.status_code == 201
    cid = comp.json()["id"]
    assert [x["id"] for x in ac.get(f"{API}/comparisons/{cid}", headers=b).json()["solutions"]] \
        == [sol["id"]]
    assert ac.get(f"{API}/comparisons/{cid}", headers=a).status_code == 404  # B's comparison
    ac.delete(f"{API}/solutions/{sol['id']}/shares/{share['id']}", headers=a)
    after = ac.get(f"{API}/comparisons/{cid}", headers=b).json()
    assert after["solutions"] == [] and sol["id"] not in str(after["metrics"])


# --- headers, CORS, logs -------------------------------------------------------------------

def test_security_headers_and_closed_cors(client: TestClient) -> None:
    r = client.get(f"{API}/health", headers={"Origin": "https://evil.example"})
    h = r.headers
    assert h["X-Content-Type-Options"] == "nosniff" and h["X-Frame-Options"] == "DENY"
    assert h["Referrer-Policy"] == "no-referrer" and h["Cache-Control"] == "no-store"
    csp = dict(p.strip().split(" ", 1) for p in h["Content-Security-Policy"].split(";"))
    assert csp["script-src"].split()[0] == "'self'" and "'unsafe-inline'" not in csp["script-src"]
    assert csp["style-src"].startswith("'self'") and csp["frame-ancestors"] == "'none'"
    assert "access-control-allow-origin" not in h
    pre = client.options(f"{API}/recordings", headers={
        "Origin": "https://evil.example", "Access-Control-Request-Method": "POST"})
    assert "access-control-allow-origin" not in pre.headers


def test_cors_only_for_configured_origins(settings: Settings, db: Database) -> None:
    s = settings.model_copy(update={"CORS_ORIGINS": "https://ui.example.org"})
    with TestClient(create_app(s, db)) as c:
        ok = c.options(f"{API}/recordings", headers={
            "Origin": "https://ui.example.org", "Access-Control-Request-Method": "POST",
            "Access-Control-Request-Headers": "X-CSRF-Token"})
        assert ok.headers["access-control-allow-origin"] == "https://ui.example.org"
        assert ok.headers["access-control-allow-credentials"] == "true"
        bad = c.get(f"{API}/health", headers={"Origin": "https://evil.example"})
        assert "access-control-allow-origin" not in bad.headers


def test_no_secrets_in_logs(acc: Settings, db: Database, sim_dir: Path,
                            caplog: pytest.LogCaptureFixture) -> None:
    with caplog.at_level(logging.DEBUG), TestClient(create_app(acc, db)) as c:
        csrf = login(c, *ADMIN)
        session = c.cookies[auth.SESSION_COOKIE]
        c.post(f"{API}/auth/users", json={"email": "a@example.org", "password": PW},
               headers={"X-CSRF-Token": csrf})
        c.post(f"{API}/auth/login", json={"email": "a@example.org", "password": "bad " + PW})
        tok = new_token(c, "a@example.org", PW)
        rec = _upload(c, bearer(tok), sim_dir)
        link = c.post(f"{API}/recordings/{rec['id']}/links", headers=bearer(tok)).json()["token"]
        c.get(f"{API}/shared/{link}")
        c.get(f"{API}/recordings", headers={auth.SHARE_HEADER: link})
        c.get(f"{API}/recordings", headers=bearer(tok + "x"))
    server = "\n".join(r.getMessage() for r in caplog.records if not r.name.startswith("httpx"))
    assert "sign-in of a@example.org" in server and "failed sign-in" in server
    for secret in (PW, ADMIN[1], tok, link, session, csrf, acc.SECRET_KEY):
        assert secret not in server
    # the filter on uvicorn's access log and the root handlers
    line = f'127.0.0.1:1 - "GET /api/v1/shared/{link}?x=1 HTTP/1.1" 200'
    assert link not in auth.redact(line) and "/shared/[redacted]" in auth.redact(line)
    assert tok not in auth.redact(f"Authorization: Bearer {tok}")
    assert PW not in auth.redact(f'{{"password": "{PW}"}}'.replace(" battery", ""))


def test_secret_generation_is_random() -> None:
    xs = {auth.new_secret() for _ in range(100)}
    assert len(xs) == 100 and all(len(x) >= 43 for x in xs)
    assert secrets.compare_digest(auth.sha256_hex("abc"), hashlib.sha256(b"abc").hexdigest())


def test_access_log_keeps_share_link_requests_redacted() -> None:
    """uvicorn's own access formatter (it unpacks record.args) with the redaction filter: the
    line is written, with the link token redacted, and no '--- Logging error ---'."""
    import io

    from uvicorn.config import LOGGING_CONFIG
    from uvicorn.logging import AccessFormatter

    link = auth.new_secret()
    out, err = io.StringIO(), io.StringIO()
    handler = logging.StreamHandler(out)
    handler.setFormatter(AccessFormatter(LOGGING_CONFIG["formatters"]["access"]["fmt"]))
    access = logging.getLogger("uvicorn.access")
    saved = (access.handlers[:], access.filters[:], access.propagate, access.level)
    access.handlers, access.propagate = [handler], False
    access.setLevel(logging.INFO)
    old_stderr = sys.stderr
    sys.stderr = err  # where logging reports its own errors
    try:
        auth.install_log_redaction()
        # the call uvicorn's h11/httptools protocols make for every request
        access.info('%s - "%s %s HTTP/%s" %d', "127.0.0.1:5000", "GET",
                    f"/api/v1/shared/{link}?x=1", "1.1", 200)
        access.info('%s - "%s %s HTTP/%s" %d', "127.0.0.1:5000", "GET", "/api/v1/health",
                    "1.1", 200)
    finally:
        sys.stderr = old_stderr
        access.handlers, access.filters, access.propagate = saved[0], saved[1], saved[2]
        access.setLevel(saved[3])
    lines = out.getvalue().splitlines()
    assert len(lines) == 2 and "Logging error" not in err.getvalue(), err.getvalue()
    assert '"GET /api/v1/shared/[redacted]?x=1 HTTP/1.1" 200' in lines[0]
    assert link not in out.getvalue() + err.getvalue()
    assert "/api/v1/health" in lines[1]
