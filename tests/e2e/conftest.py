"""Browser tests: the real backend (uvicorn subprocess, temp DATA_DIR, SQLite) + real Chromium."""

from __future__ import annotations

import contextlib
import dataclasses
import os
import secrets
import shutil
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
from field_data import field_data_path

REPO = Path(__file__).resolve().parents[2]
CHROMIUM = Path("/usr/bin/chromium")
DIST = REPO / "frontend" / "dist"
CHROMIUM_ARGS = [
    # WebGL (scattergl traces) rendered in software: no GPU here
    "--headless", "--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
    "--disable-background-networking",
    "--disable-component-update", "--disable-sync", "--no-first-run",
]

pytestmark = pytest.mark.browser


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="session")
def sample_dir() -> Path:
    return field_data_path("samples", "theresienwiese-1998", "run.json").parent


@pytest.fixture(scope="session")
def frontend_dist() -> Path:
    if not (DIST / "index.html").is_file():
        npm = shutil.which("npm")
        if npm is None or not (REPO / "frontend" / "node_modules").is_dir():
            pytest.skip("frontend/dist is not built (run: cd frontend && npm ci && npm run build)")
        subprocess.run([npm, "run", "build"], cwd=REPO / "frontend", check=True,
                       capture_output=True, timeout=300)
    return DIST


@contextlib.contextmanager
def _backend(data: Path, frontend_dist: Path,
             extra_env: dict[str, str] | None = None) -> Iterator[str]:
    """Start the backend on a free port with a fresh database in ``data``; stop it by its pid."""
    env = {
        **os.environ,
        "DATA_DIR": str(data),
        "DATABASE_URL": f"sqlite:///{data / 'app.db'}",
        "DEMO": "0",
        "JOB_BACKEND": "local",
        "FRONTEND_DIST": str(frontend_dist),
        "OPENBLAS_NUM_THREADS": "1",
        **(extra_env or {}),
    }
    bindir = Path(sys.executable).parent
    subprocess.run([str(bindir / "alembic"), "upgrade", "head"], cwd=REPO, env=env, check=True,
                   capture_output=True, timeout=120)
    port = _free_port()
    log = (data / "server.log").open("wb")
    proc = subprocess.Popen(
        # the user's path (`make run`): migrations checked, local workers started, API served
        [str(bindir / "python"), "-m", "backend", "serve", "--host", "127.0.0.1",
         "--port", str(port)],
        cwd=REPO, env=env, stdout=log, stderr=subprocess.STDOUT,
    )
    base = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 120
        while True:
            if proc.poll() is not None:
                raise RuntimeError(
                    f"backend exited with {proc.returncode}; see {data / 'server.log'}")
            try:  # ready: its workers and upload-check processes are warm
                if httpx.get(f"{base}/api/v1/ready", timeout=2).status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            if time.monotonic() > deadline:
                raise RuntimeError(f"backend not ready within 120 s; see {data / 'server.log'}")
            time.sleep(0.3)
        yield base
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=5)
        log.close()


@pytest.fixture(scope="session")
def server(tmp_path_factory: pytest.TempPathFactory, frontend_dist: Path) -> Iterator[str]:
    """The backend in local single-user mode (the default)."""
    with _backend(tmp_path_factory.mktemp("e2e-data"), frontend_dist) as base:
        yield base


@dataclasses.dataclass(frozen=True)
class AccountsServer:
    base: str
    email: str
    password: str


@pytest.fixture(scope="session")
def accounts_server(tmp_path_factory: pytest.TempPathFactory,
                    frontend_dist: Path) -> Iterator[AccountsServer]:
    """A second backend with AUTH_MODE=accounts, a random SECRET_KEY and a first admin."""
    email, password = "admin@example.org", "e2e-" + secrets.token_hex(8)
    env = {"AUTH_MODE": "accounts", "SECRET_KEY": secrets.token_hex(32),
           "ADMIN_EMAIL": email, "ADMIN_PASSWORD": password, "WORKERS": "1"}
    with _backend(tmp_path_factory.mktemp("e2e-accounts"), frontend_dist, env) as base:
        yield AccountsServer(base, email, password)


@pytest.fixture(scope="session")
def browser():  # type: ignore[no-untyped-def]
    if not CHROMIUM.exists():
        pytest.skip(f"{CHROMIUM} not installed (apt-get install chromium)")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        try:
            yield b
        finally:
            b.close()


@contextlib.contextmanager
def page_of(browser, base_url: str, width: int, height: int):  # type: ignore[no-untyped-def]
    """A page in a fresh context; ``page.errors`` collects uncaught page errors."""
    ctx = browser.new_context(viewport={"width": width, "height": height}, base_url=base_url)
    pg = ctx.new_page()
    errors: list[str] = []
    pg.on("pageerror", lambda e: errors.append(str(e)))
    pg.errors = errors  # type: ignore[attr-defined]
    try:
        yield pg
    finally:
        ctx.close()


@pytest.fixture()
def page(browser, server: str):  # type: ignore[no-untyped-def]
    with page_of(browser, server, 1500, 1000) as pg:
        yield pg


@pytest.fixture()
def screenshot_dir() -> Path | None:
    """docs/screenshots when SCREENSHOTS=1, else None (no files written)."""
    if os.environ.get("SCREENSHOTS") != "1":
        return None
    d = REPO / "docs" / "screenshots"
    d.mkdir(parents=True, exist_ok=True)
    return d


def draw_plots(page, *names: str) -> None:  # type: ignore[no-untyped-def]
    """Scroll plots into view and wait until they are drawn: the solution page draws a plot
    only when it comes near the viewport. No names: every plot on the page, top to bottom."""
    if names:
        sels = [f'[data-plot="{n}"]' for n in names]
    else:
        n = page.locator(".view [data-plot]").count()
        sels = [f":nth-match(.view [data-plot], {i + 1})" for i in range(n)]
    for i, sel in enumerate(sels):
        page.locator(sel).first.scroll_into_view_if_needed()
        js = ("(s) => document.querySelector(s)?._fullLayout" if names else
              "(i) => document.querySelectorAll('.view [data-plot]')[i]?._fullLayout")
        page.wait_for_function(js, arg=sels[i] if names else i, timeout=60_000)
