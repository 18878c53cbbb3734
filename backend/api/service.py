"""Health, info, configuration defaults."""

from __future__ import annotations

from fastapi import APIRouter, Request, Response
from sqlalchemy import text

import fusion
from backend.api.deps import DbDep, SettingsDep, err
from backend.auth import public
from backend.jobs.tasks import code_version
from backend.readiness import Readiness
from backend.schemas import ConfigDefaults, ConfigKeyInfo, Health, Info, Ready

router = APIRouter(tags=["service"])


@router.get("/health", response_model=Health, responses=err(500))
@public
def health(db: DbDep) -> Health:
    with db.session() as s:
        s.execute(text("SELECT 1"))
    return Health(status="ok", database="ok")


@router.get("/ready", response_model=Ready, responses={
    503: {"model": Ready, "description": "still starting: workers or check processes warming "
          "up", "headers": {"Retry-After": {"schema": {"type": "integer"},
                                            "description": "1: ask again in a second"}}}})
@public
def ready(request: Request, response: Response) -> Ready:
    """200 once the job workers and upload-check processes have loaded their code and numba
    kernels (the first solution then pays for neither), 503 with Retry-After before."""
    readiness: Readiness | None = getattr(request.app.state, "readiness", None)
    ok, ww, nw, wc, nc = readiness.state() if readiness is not None else (True, 0, 0, 0, 0)
    if not ok:
        response.status_code = 503
        response.headers["Retry-After"] = "1"
    return Ready(status="ready" if ok else "starting", workers_warm=ww, workers=nw,
                 checks_warm=wc, checks=nc)


@router.get("/info", response_model=Info)
@public
def info(settings: SettingsDep) -> Info:
    return Info(name="imu-dgps-fieldrun", version=fusion.__version__, code_version=code_version(),
                mode="local single-user" if settings.AUTH_MODE == "local" else "accounts",
                job_backend=settings.JOB_BACKEND,
                max_upload_mb=settings.MAX_UPLOAD_MB)


@router.get("/config/defaults", response_model=ConfigDefaults)
@public
def config_defaults() -> ConfigDefaults:
    from fusion.config import config_schema, default_config_dict

    d = default_config_dict()
    help_ = d.pop("_help", {}) or {}
    return ConfigDefaults(config=d, descriptions={str(k): str(v) for k, v in help_.items()},
                          keys=[ConfigKeyInfo.model_validate(e) for e in config_schema()])
