"""create_app(): routers under /api/v1, the error envelope, the static frontend."""

from __future__ import annotations

import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from pathlib import Path

from fastapi import APIRouter, Depends, FastAPI
from fastapi.responses import FileResponse, Response
from fastapi.staticfiles import StaticFiles
from starlette.middleware.gzip import GZipMiddleware
from starlette.types import Scope

import fusion
from backend import auth, errors, ingest, security
from backend.api import (
    auth_accounts,
    auth_sharing,
    comparisons,
    formats,
    jobs,
    openapi_doc,
    recordings,
    service,
    solutions,
    sweeps,
)
from backend.config import Settings, get_settings
from backend.db import Database, check_at_head
from backend.jobs.reaper import JobReaper

API = "/api/v1"
DEFAULT_DIST = Path(__file__).resolve().parent.parent / "frontend" / "dist"
log = logging.getLogger("backend")
ROUTERS = (service.router, auth_accounts.router, auth_sharing.router, formats.router,
           recordings.router, solutions.router, jobs.router, comparisons.router, sweeps.router)


def create_app(settings: Settings | None = None, db: Database | None = None,
               check_migrations: bool = True) -> FastAPI:
    """The ASGI app. Refuses a database that is not at the latest migration and, with
    AUTH_MODE=accounts, a weak SECRET_KEY (auth.InsecureConfigError)."""
    settings = settings or get_settings()
    auth.check_secret_key(settings)
    settings.ensure_dirs()
    db = db or Database(settings.DATABASE_URL)
    if check_migrations:
        check_at_head(db.engine)

    app = FastAPI(
        title="IMU/DGPS field runs", version=fusion.__version__,
        openapi_url=f"{API}/openapi.json", docs_url=f"{API}/docs", redoc_url=None,
        description="Field recordings of a low-cost strapdown IMU and a two-antenna DGPS, "
        "navigation solutions (Dorobantu & Zebhauser 1998), jobs and comparisons.",
        lifespan=_lifespan,
    )
    app.state.settings = settings
    app.state.db = db
    app.state.login_limiter = auth.SignInThrottle()
    app.state.password_limiter = auth.Throttle(auth.PASSWORD_CHANGE)
    errors.register(app)
    # every response compressed when the client accepts gzip (JSON series, the JS bundle);
    # server-sent events are excluded by the middleware
    app.add_middleware(GZipMiddleware, minimum_size=1024, compresslevel=5)
    auth.install_log_redaction()
    security.install(app, settings, API)
    _start_auth(app, settings, db)

    # every route authenticates (auth.authenticate); anonymous only on @auth.public routes
    api = APIRouter(prefix=API, dependencies=[Depends(auth.authenticate)])
    for r in ROUTERS:
        api.include_router(r)
    app.include_router(api)
    openapi_doc.install(app, API, ROUTERS)  # 503, 422, 401/403 of every operation

    dist = settings.FRONTEND_DIST or DEFAULT_DIST
    if (dist / "index.html").exists():
        _mount_frontend(app, dist)
    return app


@asynccontextmanager
async def _lifespan(app: FastAPI) -> AsyncIterator[None]:
    """At start: the upload staging folders of dead processes removed. While the app serves:
    the job reaper (jobs of lost workers failed and retried within
    twice HEARTBEAT_STALE_S, local workers and Celery alike) and the garbage collector of
    stored objects (backend.storage_gc)."""
    settings: Settings = app.state.settings
    try:  # uploads a crashed server was receiving: removed (never those of a live server)
        n, freed = ingest.remove_dead_staging(settings)
        if n:
            log.info("removed %d upload staging folders of dead processes (%.1f MB)", n,
                     freed / 1e6)
    except OSError:
        log.warning("removing stale upload staging folders failed", exc_info=True)
    reaper = None
    if settings.JOB_BACKEND in ("local", "celery"):
        reaper = JobReaper(app.state.db, settings)
        reaper.start()
    app.state.reaper = reaper
    from backend.storage_gc import StorageCollector

    collector = StorageCollector(app.state.db, settings)  # unreferenced stored objects
    collector.start()
    app.state.storage_gc = collector
    try:
        yield
    finally:
        collector.stop()
        if reaper is not None:
            reaper.stop()


def _start_auth(app: FastAPI, settings: Settings, db: Database) -> None:
    app.state.local_user_id = None
    if settings.AUTH_MODE == "local":
        app.state.local_user_id = auth.ensure_local_user(db)
        log.warning("AUTH_MODE=local: single-user mode without sign-in; every request acts as "
                    "the local user. Anyone who can reach %s:%s sees all data. Set "
                    "AUTH_MODE=accounts for accounts and API tokens.",
                    settings.HOST, settings.PORT)
        return
    auth.bootstrap_admin(db, settings)
    log.info("AUTH_MODE=accounts: sign-in required (session cookie or Bearer token)%s",
             "" if settings.COOKIE_SECURE else "; COOKIE_SECURE=0 (set it behind HTTPS)")


IMMUTABLE = "public, max-age=31536000, immutable"


class HashedAssets(StaticFiles):
    """Vite's content-hashed bundle files: cached for a year, never revalidated."""

    async def get_response(self, path: str, scope: Scope) -> Response:
        resp = await super().get_response(path, scope)
        if resp.status_code == 200:
            resp.headers["Cache-Control"] = IMMUTABLE
        return resp


def _mount_frontend(app: FastAPI, dist: Path) -> None:
    if (dist / "assets").is_dir():
        app.mount("/assets", HashedAssets(directory=dist / "assets"), name="assets")
    root = dist.resolve()

    @app.get("/{path:path}", include_in_schema=False)
    def spa(path: str) -> Response:
        if path == "api" or path.startswith("api/"):
            return errors.envelope(404, errors.body("not_found", f"no API endpoint /{path}"))
        candidate = (root / path).resolve()
        if path and candidate.is_file() and candidate.is_relative_to(root):
            return FileResponse(candidate)
        # the page names the hashed bundle: revalidated on every load
        return FileResponse(root / "index.html", headers={"Cache-Control": "no-cache"})
