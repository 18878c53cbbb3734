"""Sweeps and autotuning: create (validated first), list, get (with the result), delete, and
regular solutions of chosen rows. The job runs fusion.tuning on the cached preprocessed
recording (backend.jobs.tasks._sweep)."""

from __future__ import annotations

from typing import Any, Literal

from fastapi import APIRouter, Response

from backend import auth
from backend.api.deps import DbDep, Limit, Offset, SettingsDep, err
from backend.auth import CurrentUser, Viewer
from backend.errors import AppError, conflict, fusion_error_body
from backend.jobs.dispatch import notify
from backend.jobs.tasks import code_version
from backend.models import JobKind, JobStatus
from backend.schemas import (
    AutotuneCreate,
    Page,
    SolutionList,
    SweepCreate,
    SweepPublic,
    SweepSolutionsCreate,
)
from backend.store import solutions as solution_store
from backend.store import sweeps as store

router = APIRouter(tags=["sweeps"])


def _config_error(exc: Any, prefix: str) -> AppError:
    inner = fusion_error_body(exc, prefix=prefix)
    return AppError(422, inner["code"], inner["message"], inner["details"])


def validate_sweep(doc: dict[str, Any]) -> int:
    """The number of configurations of a sweep document; 422 config_error naming the key
    (``sweep.grid.noise.q_foo``)."""
    from fusion.errors import ConfigError
    from fusion.tuning import parse_sweep

    try:
        return len(parse_sweep(doc))
    except ConfigError as exc:
        raise _config_error(exc, "sweep.") from exc


def validate_autotune(body: AutotuneCreate) -> dict[str, Any]:
    """The autotune request as stored (base normalised); 422 config_error naming the key. The
    core's checks that need no recording (fusion.tuning.check_autotune) are the judge."""
    from fusion.config import parse_config
    from fusion.errors import ConfigError
    from fusion.tuning import check_autotune

    try:
        cfg = parse_config(body.base or {})
    except ConfigError as exc:
        raise _config_error(exc, "base.") from exc
    try:
        _, x0, _ = check_autotune(cfg, body.params, body.bounds, method=body.method)
    except ConfigError as exc:
        raise _config_error(exc, "") from exc
    return {"base": cfg.to_dict(), "params": list(x0),
            "bounds": {k: [float(lo), float(hi)] for k, (lo, hi) in (body.bounds or {}).items()}
            or None,
            "method": body.method, "max_evaluations": body.max_evaluations}


@router.post("/recordings/{rec_id}/sweeps", response_model=SweepPublic, status_code=202,
             responses=err(403, 404, 409, 422))
def create_sweep(rec_id: str, body: SweepCreate, p: CurrentUser, db: DbDep,
                 settings: SettingsDep) -> SweepPublic:
    auth.require(db, p, "recording", rec_id, "write")
    n_runs = validate_sweep(body.sweep)
    sw, job_id = store.create(db, settings, rec_id, JobKind.sweep, body.name or "", body.sweep,
                              n_runs, code_version(), p.user_id)
    notify(settings, [job_id])
    return sw


@router.post("/recordings/{rec_id}/autotune", response_model=SweepPublic, status_code=202,
             responses=err(403, 404, 409, 422))
def create_autotune(rec_id: str, body: AutotuneCreate, p: CurrentUser, db: DbDep,
                    settings: SettingsDep) -> SweepPublic:
    auth.require(db, p, "recording", rec_id, "write")
    spec = validate_autotune(body)
    sw, job_id = store.create(db, settings, rec_id, JobKind.autotune, body.name or "", spec,
                              None, code_version(), p.user_id)
    notify(settings, [job_id])
    return sw


@router.get("/sweeps", response_model=Page[SweepPublic], responses=err(422))
def list_sweeps(p: Viewer, db: DbDep, limit: Limit = 50, offset: Offset = 0,
                recording_id: str | None = None,
                kind: Literal[JobKind.sweep, JobKind.autotune] | None = None,
                ) -> Page[SweepPublic]:
    """Newest first; the items carry the summary, not the result."""
    return store.list_(db, limit, offset, recording_id, kind, store.sweep_clause(p))


@router.get("/sweeps/{sweep_id}", response_model=SweepPublic, responses=err(404))
def get_sweep(sweep_id: str, p: Viewer, db: DbDep) -> SweepPublic:
    store.require(db, p, sweep_id)
    return store.get(db, sweep_id)


@router.delete("/sweeps/{sweep_id}", status_code=204, response_class=Response,
               responses=err(403, 404))
def delete_sweep(sweep_id: str, p: CurrentUser, db: DbDep) -> Response:
    store.require(db, p, sweep_id, "write")
    store.delete_(db, sweep_id)
    return Response(status_code=204)


@router.post("/sweeps/{sweep_id}/solutions", response_model=SolutionList, status_code=202,
             responses=err(403, 404, 409, 422))
def create_sweep_solutions(sweep_id: str, body: SweepSolutionsCreate, p: CurrentUser,
                           db: DbDep, settings: SettingsDep) -> SolutionList:
    """Regular solutions (full results, dashboard) of chosen configurations: sweep rows by
    index; for an autotune run 0 = the base and 1 = the tuned configuration (default [1])."""
    store.require(db, p, sweep_id)
    rec_id = store.recording_id_of(db, sweep_id)
    auth.require(db, p, "recording", rec_id, "write")
    kind, status, result = store.result(db, sweep_id)
    if status != JobStatus.succeeded or result is None:
        raise conflict(f"sweep {sweep_id!r} is {status}; solutions need a finished sweep")
    with db.session() as s:
        name = store._get(s, sweep_id).name
    if kind == JobKind.sweep:
        rows = body.rows
        if rows is None:
            raise AppError(422, "validation_error", "rows: name the sweep rows (indexes)",
                           [{"field": "rows", "message": "required for a sweep"}])
        avail = {int(r["index"]): r for r in result["rows"]}
        picked: list[tuple[str, dict[str, Any]]] = []
        for i in rows:
            if i not in avail:
                raise AppError(422, "validation_error",
                               f"rows: no row {i} (the sweep has {len(avail)} rows)",
                               [{"field": "rows", "message": f"no row {i}"}])
            vals = ", ".join(f"{k}={v}" for k, v in avail[i]["values"].items())
            picked.append((f"{name} #{i}: {vals}"[:200], avail[i]["config"]))
    else:
        rows = body.rows or [1]
        cfgs = {0: ("base", _base_config(db, sweep_id)),
                1: ("tuned", result["config"])}
        for i in rows:
            if i not in cfgs:
                raise AppError(422, "validation_error",
                               "rows: an autotune run has rows 0 (base) and 1 (tuned)",
                               [{"field": "rows", "message": f"no row {i}"}])
        picked = [(f"{name}: {cfgs[i][0]}"[:200], cfgs[i][1]) for i in rows]
    sols, job_ids = solution_store.create_many(db, settings, rec_id, picked, code_version(),
                                               p.user_id)
    notify(settings, job_ids)
    return SolutionList(items=[solution_store.get(db, s.id) for s in sols])


def _base_config(db: DbDep, sweep_id: str) -> dict[str, Any]:
    from fusion.config import parse_config

    with db.session() as s:
        spec = store._get(s, sweep_id).spec
    return parse_config(spec.get("base") or {}).to_dict()
