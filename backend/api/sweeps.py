"""Sweeps and autotuning: create (validated first), list, get (with the result), delete, and
regular solutions of chosen rows. The job runs fusion.tuning on the cached preprocessed
recording (backend.jobs.tasks._sweep)."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Query, Response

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
    """The autotune request as stored (base normalised); 422 config_error naming the key.
    The checks of ``fusion.tuning.autotune`` that need no recording run here."""
    from fusion.errors import ConfigError
    from fusion.pipeline import parse_config
    from fusion.tuning import DEFAULT_TUNE_PARAMS
    from fusion.tuning.space import check_key, config_value

    try:
        cfg = parse_config(body.base or {})
    except ConfigError as exc:
        raise _config_error(exc, "base.") from exc
    base_doc = cfg.to_dict()
    params = list(body.params) if body.params else list(DEFAULT_TUNE_PARAMS[cfg.model])
    unused = {"augmented": ("noise.q_position_m", "noise.q_velocity_m_s",
                            "noise.q_heading_rad")}.get(cfg.model, ())
    try:
        if len(set(params)) != len(params):
            raise ConfigError("params", "names a parameter twice")
        for k in params:
            check_key(k, "params")
            if k in unused:
                raise ConfigError(f"params.{k}", f"not used by the {cfg.model} model (its "
                                  "process noise is in augmented.*)")
            v = config_value(base_doc, k)
            if isinstance(v, bool) or not isinstance(v, int | float) or not v > 0:
                raise ConfigError(f"params.{k}", f"must name a positive numeric setting of the "
                                  f"{cfg.model} configuration, its value is {v!r}")
        for k, (lo, hi) in (body.bounds or {}).items():
            if k not in params:
                raise ConfigError(f"bounds.{k}", "bounds given for a parameter that is not "
                                  "tuned")
            if not 0 < lo < hi:
                raise ConfigError(f"bounds.{k}", f"needs 0 < lo < hi, got [{lo:g}, {hi:g}]")
    except ConfigError as exc:
        raise _config_error(exc, "") from exc
    return {"base": base_doc, "params": params,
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
                kind: Annotated[str | None, Query(pattern="^(sweep|autotune)$")] = None,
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
    from fusion.pipeline import parse_config

    with db.session() as s:
        spec = store._get(s, sweep_id).spec
    return parse_config(spec.get("base") or {}).to_dict()
