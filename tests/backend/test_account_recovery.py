"""Accounts, round two: API tokens with an expiry and an administrator's view of them, team
invitations the invitee accepts (no user enumeration), one-time password-reset links, the
zxcvbn password rule (AUTH_MODE=accounts, SQLite and PostgreSQL through the conftest)."""

from __future__ import annotations

import hashlib
import logging
from collections.abc import Iterator
from datetime import UTC, datetime, timedelta

import pytest
import sqlalchemy as sa
from fastapi.testclient import TestClient
from sqlalchemy import select
from test_access_matrix import ADMIN, API, PW, accounts_settings, bearer, login, new_token
from test_auth import FakeClock, complete_reset, join_team, reset_link

from backend import auth
from backend.config import Settings
from backend.db import Database
from backend.main import create_app
from backend.models import ApiToken, PasswordReset, TeamInvitation, TeamMember


@pytest.fixture
def ac(settings: Settings, db: Database) -> Iterator[TestClient]:
    """An AUTH_MODE=accounts app with users a@ and b@ (password PW)."""
    with TestClient(create_app(accounts_settings(settings), db)) as c:
        csrf = login(c, *ADMIN)
        for email in ("a@example.org", "b@example.org"):
            r = c.post(f"{API}/auth/users", json={"email": email, "password": PW},
                       headers={"X-CSRF-Token": csrf})
            assert r.status_code == 201, r.text
        c.cookies.clear()
        yield c


def _uid(c: TestClient, headers: dict[str, str]) -> str:
    return str(c.get(f"{API}/auth/me", headers=headers).json()["user"]["id"])


def _token(c: TestClient, email: str, **body: object) -> tuple[str, dict]:
    h = {"X-CSRF-Token": login(c, email, PW)}
    r = c.post(f"{API}/auth/tokens", json={"name": "t", **body}, headers=h)
    c.cookies.clear()
    return r.status_code, r.json()  # type: ignore[return-value]


# --- API tokens: expiry, the administrator's listing -----------------------------------------

def test_token_expiry_is_optional_bounded_listed_and_enforced(ac: TestClient,
                                                              db: Database) -> None:
    for bad in (0, -1, auth.TOKEN_MAX_DAYS + 1, 1.5, "a week"):
        code, body = _token(ac, "a@example.org", expires_in_days=bad)
        assert code == 422, (bad, body)
    code, forever = _token(ac, "a@example.org")
    assert code == 201 and forever["expires_at"] is None
    before = datetime.now(UTC)
    code, week = _token(ac, "a@example.org", expires_in_days=7)
    assert code == 201
    exp = datetime.fromisoformat(week["expires_at"])
    assert abs((exp - before - timedelta(days=7)).total_seconds()) < 60
    listed = {t["id"]: t for t in
              ac.get(f"{API}/auth/tokens", headers=bearer(forever["token"])).json()["items"]}
    assert listed[week["id"]]["expires_at"] is not None and \
        listed[forever["id"]]["expires_at"] is None
    assert ac.get(f"{API}/auth/me", headers=bearer(week["token"])).status_code == 200
    with db.session() as s:  # a week later
        s.get(ApiToken, week["id"]).expires_at = datetime.now(UTC) - timedelta(seconds=1)
    r = ac.get(f"{API}/auth/me", headers=bearer(week["token"]))
    assert r.status_code == 401 and "expired" in r.json()["error"]["message"]
    assert ac.get(f"{API}/recordings", headers=bearer(week["token"])).status_code == 401
    assert ac.get(f"{API}/auth/me", headers=bearer(forever["token"])).status_code == 200


def test_admin_lists_a_users_tokens_without_secrets(ac: TestClient) -> None:
    ta = bearer(new_token(ac, *ADMIN))
    code, t1 = _token(ac, "a@example.org", expires_in_days=30, read_only=True)
    code, t2 = _token(ac, "a@example.org")
    tb = bearer(new_token(ac, "b@example.org", PW))
    a_id = _uid(ac, bearer(t2["token"]))
    r = ac.get(f"{API}/auth/users/{a_id}/tokens", headers=ta)
    assert r.status_code == 200
    items = r.json()["items"]
    assert [t["id"] for t in items] == [t1["id"], t2["id"]]
    assert items[0]["read_only"] is True and items[0]["expires_at"] is not None
    assert all("token" not in t for t in items)
    assert t1["token"] not in r.text and t2["token"] not in r.text
    # only administrators; an unknown user is 404
    assert ac.get(f"{API}/auth/users/{a_id}/tokens", headers=tb).status_code == 403
    assert ac.get(f"{API}/auth/users/{a_id}/tokens",
                  headers=bearer(t2["token"])).status_code == 403
    assert ac.get(f"{API}/auth/users/nope/tokens", headers=ta).status_code == 404
    # the administrator revokes them; the listing shows when
    assert ac.delete(f"{API}/auth/users/{a_id}/tokens", headers=ta).json() == \
        {"tokens_revoked": 2}
    after = ac.get(f"{API}/auth/users/{a_id}/tokens", headers=ta).json()["items"]
    assert all(t["revoked_at"] is not None for t in after)


# --- one-time password-reset links -------------------------------------------------------------

def test_reset_link_is_one_time_and_ends_sessions_and_tokens(ac: TestClient,
                                                             db: Database) -> None:
    ta = bearer(new_token(ac, *ADMIN))
    tok = bearer(new_token(ac, "a@example.org", PW))
    a_id = _uid(ac, tok)
    browser = TestClient(ac.app)
    login(browser, "a@example.org", PW)
    assert browser.get(f"{API}/auth/me").status_code == 200
    r = ac.post(f"{API}/auth/users/{a_id}/password-reset", headers=ta)
    assert r.status_code == 201
    link = r.json()
    secret = link["token"]
    assert link["path"] == f"#/reset?token={secret}" and "password" not in link
    exp = datetime.fromisoformat(link["expires_at"]) - datetime.now(UTC)
    assert timedelta(minutes=59) < exp <= timedelta(seconds=auth.RESET_LINK_TTL_S)
    with db.session() as s:  # stored only as its sha256
        stored = s.scalars(select(PasswordReset.token_sha256)).all()
    assert stored == [hashlib.sha256(secret.encode()).hexdigest()]
    # until it is used nothing changes: the old password, the sessions and tokens all work
    assert browser.get(f"{API}/auth/me").status_code == 200
    assert ac.get(f"{API}/auth/me", headers=tok).status_code == 200
    # a weak password is refused and the link stays usable
    r = complete_reset(ac, secret, "password1234")
    assert r.status_code == 422 and r.json()["error"]["details"][0]["field"] == "new_password"
    r = complete_reset(ac, secret, "a brand new passphrase")
    # the sessions: the browser's and the one new_token signed in with
    assert r.status_code == 200 and r.json() == {"sessions_ended": 2, "tokens_revoked": 1}
    assert browser.get(f"{API}/auth/me").status_code == 401
    assert ac.get(f"{API}/auth/me", headers=tok).status_code == 401
    assert ac.post(f"{API}/auth/login", json={"email": "a@example.org", "password": PW}
                   ).status_code == 401
    login(ac, "a@example.org", "a brand new passphrase")
    ac.cookies.clear()
    # used once: the second time is refused, as a wrong secret is
    second = complete_reset(ac, secret, "another new passphrase")
    wrong = complete_reset(ac, "x" + secret, "another new passphrase")
    assert second.status_code == wrong.status_code == 400
    assert second.json() == wrong.json()
    assert second.json()["error"]["code"] == "invalid_token"


def test_reset_link_expires_and_a_new_one_replaces_it(ac: TestClient, db: Database) -> None:
    ta = bearer(new_token(ac, *ADMIN))
    a_id = _uid(ac, bearer(new_token(ac, "a@example.org", PW)))
    old = reset_link(ac, ta, a_id)
    new = reset_link(ac, ta, a_id)
    wrong = complete_reset(ac, auth.new_secret(), "a brand new passphrase").json()
    assert complete_reset(ac, old, "a brand new passphrase").json() == wrong  # replaced
    with db.session() as s:
        assert s.scalar(select(sa.func.count()).select_from(PasswordReset)) == 1
        r = s.scalar(select(PasswordReset))
        assert r is not None
        r.expires_at = datetime.now(UTC) - timedelta(seconds=1)  # an hour later
    r = complete_reset(ac, new, "a brand new passphrase")
    assert r.status_code == 400 and r.json() == wrong  # expired: the same answer, no detail
    login(ac, "a@example.org", PW)  # the password did not change


def test_reset_failures_are_throttled_per_address_and_a_reset_clears_the_sign_in_throttle(
        ac: TestClient) -> None:
    clock = FakeClock()
    ac.app.state.login_limiter = auth.SignInThrottle(clock)  # type: ignore[attr-defined]
    ta = bearer(new_token(ac, *ADMIN))
    b_id = _uid(ac, bearer(new_token(ac, "b@example.org", PW)))
    guesser = TestClient(ac.app, client=("198.51.100.40", 1))
    codes = [complete_reset(guesser, auth.new_secret(), "a brand new passphrase").status_code
             for _ in range(auth.SIGNIN_IP.free + 1)]
    assert codes == [400] * auth.SIGNIN_IP.free + [429]
    r = complete_reset(guesser, auth.new_secret(), "a brand new passphrase")
    assert r.status_code == 429 and int(r.headers["Retry-After"]) >= 1
    # an attacker has throttled B's sign-in from clients B never used
    for _ in range(auth.SIGNIN_ACCOUNT.free + 1):
        TestClient(ac.app, client=("198.51.100.41", 1)).post(
            f"{API}/auth/login", json={"email": "b@example.org", "password": "nope" * 3})
    fresh = TestClient(ac.app, client=("203.0.113.41", 1))
    assert fresh.post(f"{API}/auth/login", json={"email": "b@example.org", "password": PW}
                      ).status_code == 429
    # B completes a reset from another address: the account's throttle starts again
    user = TestClient(ac.app, client=("203.0.113.42", 1))
    assert complete_reset(user, reset_link(ac, ta, b_id), "b brand new passphrase"
                          ).status_code == 200
    assert fresh.post(f"{API}/auth/login", json={"email": "b@example.org",
                                                 "password": "b brand new passphrase"}
                      ).status_code == 200


def test_reset_secret_and_new_password_stay_out_of_the_logs(
        ac: TestClient, caplog: pytest.LogCaptureFixture) -> None:
    ta = bearer(new_token(ac, *ADMIN))
    a_id = _uid(ac, bearer(new_token(ac, "a@example.org", PW)))
    with caplog.at_level(logging.DEBUG):
        secret = reset_link(ac, ta, a_id)
        assert complete_reset(ac, secret, "a brand new passphrase").status_code == 200
        complete_reset(ac, secret, "a brand new passphrase")
    server = "\n".join(r.getMessage() for r in caplog.records if not r.name.startswith("httpx"))
    assert "password-reset link for a@example.org issued" in server
    assert "reset through a one-time link" in server
    assert secret not in server and "a brand new passphrase" not in server


def test_the_old_admin_set_password_endpoint_is_gone(ac: TestClient) -> None:
    ta = bearer(new_token(ac, *ADMIN))
    a_id = _uid(ac, bearer(new_token(ac, "a@example.org", PW)))
    r = ac.post(f"{API}/auth/users/{a_id}/password", json={"new_password": "whatever passphrase"},
                headers=ta)
    assert r.status_code in (404, 405)
    assert "/api/v1/auth/users/{user_id}/password" not in ac.get(
        f"{API}/openapi.json").json()["paths"]


# --- team invitations --------------------------------------------------------------------------

class StatementCounter:
    """SQL statements the app sends (the database work of a request)."""

    def __init__(self, db: Database) -> None:
        self.engine = db.engine
        self.statements: list[str] = []

    def __enter__(self) -> StatementCounter:
        sa.event.listen(self.engine, "before_cursor_execute", self._add)
        return self

    def __exit__(self, *exc: object) -> None:
        sa.event.remove(self.engine, "before_cursor_execute", self._add)

    def _add(self, conn: object, cursor: object, statement: str, *args: object) -> None:
        self.statements.append(statement.split()[0].upper())


def test_invitation_answer_does_not_tell_whether_a_user_exists(ac: TestClient,
                                                               db: Database) -> None:
    a = bearer(new_token(ac, "a@example.org", PW))
    team = ac.post(f"{API}/teams", json={"name": "crew"}, headers=a).json()["id"]
    answers, work = [], []
    for email in ("b@example.org", "nobody@example.org"):
        with StatementCounter(db) as counter:
            r = ac.post(f"{API}/teams/{team}/invitations", json={"email": email}, headers=a)
        answers.append((r.status_code, sorted(r.json()), r.json()["email"]))
        work.append(counter.statements)
    assert answers == [(202, ["created_at", "email", "expires_at", "id", "team_id"],
                        "b@example.org"),
                       (202, ["created_at", "email", "expires_at", "id", "team_id"],
                        "nobody@example.org")]
    assert work[0] == work[1], work  # the same statements for a user and for nobody
    # nobody became a member by being invited
    members = ac.get(f"{API}/teams/{team}", headers=a).json()["members"]
    assert [m["email"] for m in members] == ["a@example.org"]


def test_invitee_accepts_or_declines_owner_lists_and_cancels(ac: TestClient,
                                                            db: Database) -> None:
    a = bearer(new_token(ac, "a@example.org", PW))
    b = bearer(new_token(ac, "b@example.org", PW))
    team = ac.post(f"{API}/teams", json={"name": "crew"}, headers=a).json()["id"]
    inv = ac.post(f"{API}/teams/{team}/invitations", json={"email": " B@Example.org"},
                  headers=a).json()
    assert inv["email"] == "b@example.org"
    assert ac.get(f"{API}/teams/{team}", headers=b).status_code == 404  # not a member yet
    mine = ac.get(f"{API}/invitations", headers=b).json()["items"]
    assert [(x["id"], x["team_name"], x["invited_by"]) for x in mine] == \
        [(inv["id"], "crew", "a@example.org")]
    assert ac.get(f"{API}/invitations", headers=a).json()["items"] == []
    pending = ac.get(f"{API}/teams/{team}/invitations", headers=a).json()["items"]
    assert [x["id"] for x in pending] == [inv["id"]]
    # the owner cannot accept for B; B can
    assert ac.post(f"{API}/invitations/{inv['id']}/accept", headers=a).status_code == 404
    r = ac.post(f"{API}/invitations/{inv['id']}/accept", headers=b)
    assert r.status_code == 200 and {m["email"] for m in r.json()["members"]} == \
        {"a@example.org", "b@example.org"}
    assert ac.get(f"{API}/invitations", headers=b).json()["items"] == []
    assert ac.get(f"{API}/teams/{team}/invitations", headers=a).json()["items"] == []
    assert ac.post(f"{API}/invitations/{inv['id']}/accept", headers=b).status_code == 404
    # a member who is not the owner may neither invite nor see the invitations
    assert ac.post(f"{API}/teams/{team}/invitations", json={"email": "c@example.org"},
                   headers=b).status_code == 403
    assert ac.get(f"{API}/teams/{team}/invitations", headers=b).status_code == 403
    # decline, cancel
    t2 = ac.post(f"{API}/teams", json={"name": "second"}, headers=a).json()["id"]
    i2 = ac.post(f"{API}/teams/{t2}/invitations", json={"email": "b@example.org"},
                 headers=a).json()["id"]
    assert ac.post(f"{API}/invitations/{i2}/decline", headers=b).status_code == 204
    assert ac.get(f"{API}/teams/{t2}", headers=b).status_code == 404
    assert ac.post(f"{API}/invitations/{i2}/accept", headers=b).status_code == 404
    i3 = ac.post(f"{API}/teams/{t2}/invitations", json={"email": "b@example.org"},
                 headers=a).json()["id"]
    assert ac.delete(f"{API}/teams/{t2}/invitations/{i3}", headers=a).status_code == 204
    assert ac.post(f"{API}/invitations/{i3}/accept", headers=b).status_code == 404
    assert ac.delete(f"{API}/teams/{t2}/invitations/{i3}", headers=a).status_code == 404
    with db.session() as s:
        assert s.get(TeamMember, (t2, _uid(ac, b))) is None


def test_invitations_lapse_and_are_renewed(ac: TestClient, db: Database) -> None:
    a = bearer(new_token(ac, "a@example.org", PW))
    b = bearer(new_token(ac, "b@example.org", PW))
    team = ac.post(f"{API}/teams", json={"name": "crew"}, headers=a).json()["id"]
    inv = ac.post(f"{API}/teams/{team}/invitations", json={"email": "b@example.org"},
                  headers=a).json()
    lapse = datetime.fromisoformat(inv["expires_at"]) - datetime.now(UTC)
    assert timedelta(days=auth.INVITATION_TTL_DAYS) - lapse < timedelta(minutes=1)
    with db.session() as s:  # a week later
        s.get(TeamInvitation, inv["id"]).expires_at = datetime.now(UTC) - timedelta(seconds=1)
    assert ac.get(f"{API}/invitations", headers=b).json()["items"] == []
    assert ac.get(f"{API}/teams/{team}/invitations", headers=a).json()["items"] == []
    assert ac.post(f"{API}/invitations/{inv['id']}/accept", headers=b).status_code == 404
    # inviting again gives a fresh week; deleting the team takes its invitations
    again = ac.post(f"{API}/teams/{team}/invitations", json={"email": "b@example.org"},
                    headers=a).json()
    assert datetime.fromisoformat(again["expires_at"]) > datetime.now(UTC) + timedelta(days=6)
    assert ac.delete(f"{API}/teams/{team}", headers=a).status_code == 204
    assert ac.get(f"{API}/invitations", headers=b).json()["items"] == []
    with db.session() as s:
        assert s.scalar(select(sa.func.count()).select_from(TeamInvitation)) == 0


def test_a_member_who_joined_can_be_removed(ac: TestClient) -> None:
    a = bearer(new_token(ac, "a@example.org", PW))
    b = bearer(new_token(ac, "b@example.org", PW))
    team = ac.post(f"{API}/teams", json={"name": "crew"}, headers=a).json()["id"]
    join_team(ac, a, b, team, "b@example.org")
    assert ac.get(f"{API}/teams/{team}", headers=b).status_code == 200
    assert ac.delete(f"{API}/teams/{team}/members/{_uid(ac, b)}", headers=a).status_code == 204
    assert ac.get(f"{API}/teams/{team}", headers=b).status_code == 404


# --- the zxcvbn rule ---------------------------------------------------------------------------

def test_zxcvbn_refuses_guessable_passwords_with_its_feedback(ac: TestClient) -> None:
    ta = bearer(new_token(ac, *ADMIN))
    # all pass the built-in rule (length, variety, common list, runs); zxcvbn scores them < 3
    for pw in ("Summer2024!", "monkey123456", "baseball2020", "p@ssw0rd2020"):
        assert auth.password_weakness(pw) is None
        r = ac.post(f"{API}/auth/users", json={"email": "zorblax.quentin@example.org",
                                               "password": pw}, headers=ta)
        assert r.status_code == 422, (pw, r.text)
        msg = r.json()["error"]["message"]
        assert "too easy to guess" in msg and "at least 3" in msg, msg
        assert "commonly used password" in msg or "Add another word" in msg, msg
    # the e-mail and its name part count as known words: strong alone, weak for this user
    assert auth.password_strength("zorblaxquentin") is None
    r = ac.post(f"{API}/auth/users", json={"email": "zorblax.quentin@example.org",
                                           "password": "zorblaxquentin"}, headers=ta)
    assert r.status_code == 422 and "too easy to guess" in r.json()["error"]["message"]
    r = ac.post(f"{API}/auth/users", json={"email": "zorblax.quentin@example.org",
                                           "password": "plum orbit 7 lantern"}, headers=ta)
    assert r.status_code == 201


def test_weak_admin_password_refused_at_start(settings: Settings, db: Database) -> None:
    s = accounts_settings(settings).model_copy(update={"ADMIN_PASSWORD": "Summer2024!"})
    with pytest.raises(auth.InsecureConfigError, match="too easy to guess"):
        create_app(s, db)
