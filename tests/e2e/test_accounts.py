"""Accounts mode in Chromium: sign-in page on 401, CSRF header on writes (from the login answer
and, after a reload, from the fr_csrf cookie), API tokens page, sign-out, a shared link opened
without signing in, a team invitation accepted by the invitee, a one-time reset link."""

from __future__ import annotations

import re
from pathlib import Path

import httpx
import pytest

from tests.e2e.conftest import AccountsServer, page_of

pytestmark = pytest.mark.browser

RUN_FILES = ["run.json", "daq.txt", "calibration.json", "rover1_cp.pos", "rover2_cp.pos",
             "rover1_pr.pos", "rover2_pr.pos"]


@pytest.fixture()
def apage(browser, accounts_server: AccountsServer):  # type: ignore[no-untyped-def]
    with page_of(browser, accounts_server.base, 1400, 900) as pg:
        yield pg


def _sign_in(page, acc: AccountsServer) -> None:  # type: ignore[no-untyped-def]
    page.fill("#signin-email", acc.email)
    page.fill("#signin-password", acc.password)
    page.click("#signin-submit")


def test_sign_in_tokens_sign_out(apage, accounts_server: AccountsServer) -> None:  # type: ignore[no-untyped-def]
    page, acc = apage, accounts_server
    page.goto("/#/")
    # the list answers 401 -> the sign-in page, with the way back
    page.wait_for_selector("#signin-form", timeout=15_000)
    assert "next=" in page.url
    assert "single-user" not in page.locator("#banner").inner_text().lower()

    page.fill("#signin-email", acc.email)
    page.fill("#signin-password", "wrong-password-123")
    page.click("#signin-submit")
    page.wait_for_selector("#signin-error [role=alert]")
    assert "wrong e-mail or password" in page.locator("#signin-error").inner_text().lower()

    _sign_in(page, acc)
    page.wait_for_selector("#rec-table p", timeout=15_000)
    assert "no recordings yet" in page.locator("#rec-table").inner_text().lower()
    page.wait_for_selector("#user-email")
    assert page.locator("#user-email").inner_text() == acc.email

    # API tokens: create (POST with X-CSRF-Token from the login answer), secret shown once
    page.click("#user-box a[href='#/auth/tokens']")
    page.wait_for_selector("#token-form")
    page.fill("#token-name", "e2e script")
    page.check("#token-readonly")
    page.select_option("#token-expiry", "30")
    page.click("#token-create")
    page.wait_for_selector("#token-value")
    secret = page.locator("#token-value").inner_text().strip()
    assert "It expires on" in page.locator("#token-secret").inner_text()
    page.wait_for_selector("#tokens-table tbody tr")
    row = page.locator("#tokens-table tbody tr").first
    assert "e2e script" in row.inner_text() and "read-only" in row.inner_text()
    expires = row.locator(".token-expires").inner_text()  # 30 days from now, in UTC
    listed = httpx.get(f"{acc.base}/api/v1/auth/tokens",
                       headers={"Authorization": f"Bearer {secret}"}).json()["items"]
    mine = next(t for t in listed if t["name"] == "e2e script")
    assert expires.startswith(mine["expires_at"][:10]) and expires.endswith("UTC")
    assert secret not in page.locator("#tokens-table").inner_text()
    bearer = {"Authorization": f"Bearer {secret}"}
    assert httpx.get(f"{acc.base}/api/v1/recordings", headers=bearer).status_code == 200
    # read-only: a write is refused
    r = httpx.post(f"{acc.base}/api/v1/auth/tokens", headers=bearer, json={"name": "x"})
    assert r.status_code == 403

    # after a reload the CSRF token comes from the fr_csrf cookie: revoking (DELETE) works
    page.reload()
    page.wait_for_selector("#tokens-table tbody tr button")
    assert page.locator("#token-value").count() == 0  # shown once only
    page.click("#tokens-table tbody tr button")
    page.wait_for_function(
        "() => !document.querySelector('#tokens-table tbody tr button')", timeout=10_000)
    assert httpx.get(f"{acc.base}/api/v1/recordings", headers=bearer).status_code == 401

    jar = {c["name"]: c["value"] for c in page.context.cookies()}
    assert httpx.get(f"{acc.base}/api/v1/auth/me", cookies=jar).status_code == 200
    page.click("#signout")
    page.wait_for_selector("#signin-form")
    assert page.locator("#user-email").count() == 0
    page.goto("/#/upload")
    page.goto("/#/")
    page.wait_for_selector("#signin-form", timeout=15_000)
    # the session ended server-side: its cookie no longer works
    assert httpx.get(f"{acc.base}/api/v1/auth/me", cookies=jar).status_code == 401
    assert not page.errors  # type: ignore[attr-defined]


def test_change_password(apage, accounts_server: AccountsServer) -> None:  # type: ignore[no-untyped-def]
    page, acc = apage, accounts_server
    new_pw = "e2e changed password 42"
    page.goto("/#/auth/tokens")
    page.wait_for_selector("#signin-form", timeout=15_000)
    _sign_in(page, acc)
    page.wait_for_selector("#password-form", timeout=15_000)
    try:
        page.fill("#pw-current", acc.password)
        page.fill("#pw-new", new_pw)
        page.fill("#pw-again", new_pw + "x")
        page.click("#pw-submit")
        page.wait_for_selector("#pw-message [role=alert]")
        assert "differ" in page.locator("#pw-message").inner_text()
        page.fill("#pw-current", "not the password")
        page.fill("#pw-again", new_pw)
        page.click("#pw-submit")
        page.wait_for_function(
            "() => document.querySelector('#pw-message').innerText.includes('wrong password')")
        page.fill("#pw-current", acc.password)
        page.fill("#pw-new", new_pw)
        page.fill("#pw-again", new_pw)
        page.click("#pw-submit")
        page.wait_for_selector("#pw-message .ok")
        assert "password changed" in page.locator("#pw-message").inner_text().lower()
        assert page.locator("#pw-current").input_value() == ""
        # the old password no longer signs in, the new one does
        old = httpx.post(f"{acc.base}/api/v1/auth/login",
                         json={"email": acc.email, "password": acc.password})
        assert old.status_code == 401
        page.click("#signout")
        page.wait_for_selector("#signin-form")
        page.fill("#signin-email", acc.email)
        page.fill("#signin-password", new_pw)
        page.click("#signin-submit")
        page.wait_for_selector("#user-email", timeout=15_000)
    finally:  # the other tests sign in with acc.password
        with httpx.Client(base_url=f"{acc.base}/api/v1", timeout=30) as c:
            r = c.post("/auth/login", json={"email": acc.email, "password": new_pw})
            if r.status_code == 200:
                c.post("/auth/password", json={"current_password": new_pw,
                                               "new_password": acc.password},
                       headers={"X-CSRF-Token": r.json()["csrf_token"]})
    assert httpx.post(f"{acc.base}/api/v1/auth/login",
                      json={"email": acc.email, "password": acc.password}).status_code == 200
    assert not page.errors  # type: ignore[attr-defined]


def test_shared_link_opens_read_only(apage, accounts_server: AccountsServer,  # type: ignore[no-untyped-def]
                                     sample_dir: Path) -> None:
    acc = accounts_server
    with httpx.Client(base_url=f"{acc.base}/api/v1", timeout=120) as c:
        login = c.post("/auth/login", json={"email": acc.email, "password": acc.password})
        assert login.status_code == 200
        csrf = {"X-CSRF-Token": login.json()["csrf_token"]}
        files = [("files", (f, (sample_dir / f).read_bytes())) for f in RUN_FILES]
        up = c.post("/recordings", files=files, data={"name": "shared-e2e"}, headers=csrf)
        assert up.status_code == 201, up.text
        rec_id = up.json()["id"]
        link = c.post(f"/recordings/{rec_id}/links", headers=csrf)
        assert link.status_code == 201, link.text
        token = link.json()["token"]

    page = apage  # a fresh context: not signed in
    page.goto(f"/#/shared/{token}")
    page.wait_for_selector("#shared-banner", timeout=15_000)
    page.wait_for_selector("h1:has-text('shared-e2e')")
    assert page.locator("#signin-form").count() == 0
    # nothing that writes: no configure form, no sweep form
    assert page.locator("#sweep-form").count() == 0
    assert page.locator(".cfg-name").count() == 0
    # the page keeps reading with the link (processing finishes, the report loads)
    page.wait_for_selector("#solutions", timeout=120_000)
    page.wait_for_function(  # the list loads after the section appears ("Loading…")
        "() => !document.querySelector('#solutions').innerText.includes('Loading')",
        timeout=30_000)
    assert re.search(r"no solutions", page.locator("#solutions").inner_text(), re.I)
    # a revoked / wrong link says so
    page.goto("/#/shared/not-a-real-token")
    page.wait_for_selector(".error-box", timeout=15_000)
    assert page.locator("#signin-form").count() == 0


def test_sharing_from_the_recording_page(apage, browser, accounts_server: AccountsServer,  # type: ignore[no-untyped-def]
                                         sample_dir: Path) -> None:
    """The owner creates a team, shares the recording with it, then makes a read-only link
    that opens without signing in, and revokes it."""
    import time

    acc = accounts_server
    with httpx.Client(base_url=f"{acc.base}/api/v1", timeout=120) as c:
        login = c.post("/auth/login", json={"email": acc.email, "password": acc.password})
        csrf = {"X-CSRF-Token": login.json()["csrf_token"]}
        files = [("files", (f, (sample_dir / f).read_bytes())) for f in RUN_FILES]
        up = c.post("/recordings", files=files, data={"name": "sharing-e2e"}, headers=csrf)
        assert up.status_code in (200, 201), up.text  # 200: the same bundle as another test's
        rec_id, rec_name = up.json()["id"], up.json()["name"]
        deadline = time.monotonic() + 180
        while c.get(f"/recordings/{rec_id}").json()["status"] in ("pending", "processing"):
            assert time.monotonic() < deadline, "processing took too long"
            time.sleep(1)
    page = apage
    page.goto(f"/#/recordings/{rec_id}")
    page.wait_for_selector("#signin-form", timeout=15_000)
    _sign_in(page, acc)
    page.wait_for_selector("#sharing #share-form", timeout=60_000)
    page.fill("#team-name", "survey crew")
    page.click("#team-create")
    page.wait_for_function(
        "() => document.querySelector('#share-team').innerText.includes('survey crew')")
    # inviting by e-mail: pending until the invitee accepts; the owner sees and cancels it
    page.fill("#team-member", "someone-invited@example.org")
    page.click("#team-invite")
    page.wait_for_selector("#team-invitations tbody tr")
    assert "someone-invited@example.org" in page.locator("#team-invitations").inner_text()
    assert "they join when they accept" in page.locator("#share-message").inner_text()
    page.click("#team-invitations tbody tr button")
    page.wait_for_function("() => !document.querySelector('#team-invitations tbody tr')")
    page.select_option("#share-permission", "write")
    page.click("#share-submit")
    page.wait_for_selector("#share-teams tbody tr")
    row = page.locator("#share-teams tbody tr").first.inner_text()
    assert "survey crew" in row and "write" in row
    page.click("#share-teams tbody tr button")
    page.wait_for_function("() => !document.querySelector('#share-teams tbody tr')")
    assert "not shared with a team" in page.locator("#share-teams").inner_text().lower()

    page.click("#share-link-create")
    page.wait_for_selector("#share-link-url")
    url = page.locator("#share-link-url").inner_text().strip()
    assert "#/shared/" in url
    token = url.split("#/shared/")[1]
    page.wait_for_selector("#share-links tbody tr")
    assert token not in page.locator("#share-links").inner_text()  # the secret is shown once
    n_links = page.locator("#share-links tbody tr").count()

    viewer = browser.new_context(viewport={"width": 1200, "height": 800})
    try:
        v = viewer.new_page()
        v.goto(url)
        v.wait_for_selector(f"h1:has-text('{rec_name}')", timeout=30_000)
        assert v.locator("#signin-form").count() == 0
        assert v.locator("#sharing").count() == 0  # a link viewer cannot share
        page.click("#share-links tbody tr:last-child button")  # the newest link
        page.wait_for_function(
            f"() => document.querySelectorAll('#share-links tbody tr').length < {n_links}")
        v.goto(f"{acc.base}/#/")
        v.goto(url)
        v.wait_for_selector(".error-box", timeout=15_000)
    finally:
        viewer.close()
    assert not page.errors  # type: ignore[attr-defined]


def test_invitation_accepted_and_reset_link_completed(apage, accounts_server: AccountsServer  # type: ignore[no-untyped-def]
                                                      ) -> None:
    """The admin invites a new user to a team and issues a reset link (API); the user accepts
    the invitation on the invitations page and sets a new password through the link."""
    import secrets

    acc, page = accounts_server, apage
    email = f"crew-{secrets.token_hex(4)}@example.org"
    first_pw, new_pw = "quiet harbour 19 lanterns", "amber falcon 42 meadows"
    with httpx.Client(base_url=f"{acc.base}/api/v1", timeout=60) as c:
        login = c.post("/auth/login", json={"email": acc.email, "password": acc.password})
        csrf = {"X-CSRF-Token": login.json()["csrf_token"]}
        user = c.post("/auth/users", json={"email": email, "password": first_pw}, headers=csrf)
        assert user.status_code == 201, user.text
        team = c.post("/teams", json={"name": "night shift"}, headers=csrf).json()
        inv = c.post(f"/teams/{team['id']}/invitations", json={"email": email}, headers=csrf)
        assert inv.status_code == 202, inv.text
    page.goto("/#/auth/invitations")
    page.wait_for_selector("#signin-form", timeout=15_000)
    page.fill("#signin-email", email)
    page.fill("#signin-password", first_pw)
    page.click("#signin-submit")
    page.wait_for_selector("#invitations tbody tr", timeout=15_000)
    assert page.locator("#invitations-link").inner_text() == "Invitations (1)"
    row = page.locator("#invitations tbody tr").first.inner_text()
    assert "night shift" in row and acc.email in row
    page.click("#invitations tbody tr .invitation-accept")
    page.wait_for_selector("#invitations-message .ok")
    assert "member of “night shift”" in page.locator("#invitations-message").inner_text()
    page.wait_for_function("() => document.querySelector('#invitations-link')?.innerText "
                           "=== 'Invitations'")
    assert "No pending invitations" in page.locator("#invitations").inner_text()
    # the administrator issues a one-time reset link; the user opens it (signed out)
    with httpx.Client(base_url=f"{acc.base}/api/v1", timeout=60) as c:
        login = c.post("/auth/login", json={"email": acc.email, "password": acc.password})
        csrf = {"X-CSRF-Token": login.json()["csrf_token"]}
        members = c.get(f"/teams/{team['id']}").json()["members"]
        assert email in [m["email"] for m in members]
        uid = next(m["user_id"] for m in members if m["email"] == email)
        link = c.post(f"/auth/users/{uid}/password-reset", headers=csrf).json()
    page.click("#signout")
    page.wait_for_selector("#signin-form")
    page.goto(f"/{link['path']}")
    page.wait_for_selector("#reset-form", timeout=15_000)
    assert link["token"] not in page.url  # the secret leaves the address bar
    page.fill("#reset-new", "Summer2024!")
    page.fill("#reset-again", "Summer2024!")
    page.click("#reset-submit")
    page.wait_for_selector("#reset-message [role=alert]")
    assert "too easy to guess" in page.locator("#reset-message").inner_text()
    page.fill("#reset-new", new_pw)
    page.fill("#reset-again", new_pw)
    page.click("#reset-submit")
    page.wait_for_selector("#reset-done")
    assert "session(s) signed out" in page.locator("#reset-done").inner_text()
    assert page.locator("#signin-form").count() == 0  # no detour to the sign-in page
    ok = httpx.post(f"{acc.base}/api/v1/auth/login", json={"email": email, "password": new_pw})
    assert ok.status_code == 200
    again = httpx.post(f"{acc.base}/api/v1/auth/password-reset",
                       json={"token": link["token"], "new_password": "other amber 7 falcons"})
    assert again.status_code == 400  # used once
    assert not page.errors  # type: ignore[attr-defined]
