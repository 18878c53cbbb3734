"""Solution queries."""

from __future__ import annotations

import logging
import re
from typing import Any

from sqlalchemy import case, func, select, update
from sqlalchemy.orm import Session

from backend.config import Settings
from backend.db import Database
from backend.errors import AppError, conflict, fusion_error_body, not_found
from backend.models import Job, JobKind, JobStatus, Recording, RecordingStatus, Solution
from backend.schemas import Page, SolutionPublic
from backend.storage import get_store, keys
from backend.store.convert import solution_public
from backend.store.shares import forget_shares
from fusion.errors import ConfigError

METRIC_KEY = re.compile(r"\w+")  # as the documented sort pattern


def _metric_number(db: Database, key: str) -> Any:
    """metrics[key] as a number for sorting; NULL (sorted last) where it is not a number (an
    object such as metrics.reference, a string, missing), on SQLite and PostgreSQL alike."""
    value = Solution.metrics[key]
    if db.engine.dialect.name == "postgresql":
        is_number = func.json_typeof(value) == "number"
    else:
        is_number = func.json_type(Solution.metrics, f'$."{key}"').in_(("real", "integer"))
    return case((is_number, value.as_float()), else_=None)


def _get(s: Session, sol_id: str) -> Solution:
    sol = s.get(Solution, sol_id)
    if sol is None:
        raise not_found("solution", sol_id)
    return sol


def get(db: Database, sol_id: str) -> SolutionPublic:
    with db.session() as s:
        return solution_public(s, _get(s, sol_id))


def create_many(db: Database, settings: Settings, rec_id: str,
                items: list[tuple[str, dict[str, Any]]], code_version: str,
                owner_id: str | None = None, field_prefix: str | None = None,
                ) -> tuple[list[SolutionPublic], list[str]]:
    """Create solutions (validated configs) and their solve jobs; returns them and job ids.

    A configuration asking for a GPS solution the processed recording does not have is
    refused (422 naming ``<field_prefix>gps_solution``; default prefix ``configs[i].``)."""
    with db.session() as s:
        rec = s.get(Recording, rec_id)
        if rec is None:
            raise not_found("recording", rec_id)
        if rec.status == RecordingStatus.failed:
            raise conflict(f"recording {rec_id!r} failed processing; fix or retry it first")
        _check_gps_solutions(rec, items, field_prefix)
        out, job_ids = [], []
        n = s.scalar(select(func.count()).select_from(Solution)
                     .where(Solution.recording_id == rec_id)) or 0
        for i, (name, cfg) in enumerate(items):
            sol = Solution(recording_id=rec_id, name=name or f"solution {n + i + 1}", config=cfg,
                           code_version=code_version, status=JobStatus.queued,
                           owner_id=owner_id)
            s.add(sol)
            s.flush()
            job = Job(kind=JobKind.solve, target_id=sol.id, recording_id=rec_id,
                      solution_id=sol.id, timeout_s=settings.JOB_TIMEOUT_S)
            s.add(job)
            s.flush()
            job_ids.append(job.id)
            out.append(solution_public(s, sol))
    return out, job_ids


def _check_gps_solutions(rec: Recording, items: list[tuple[str, dict[str, Any]]],
                         field_prefix: str | None) -> None:
    have = ((rec.report or {}).get("recording") or {}).get("gps_solutions")
    if not have:  # not processed yet: the solve job checks it
        return
    for i, (_, cfg) in enumerate(items):
        want = cfg.get("gps_solution", "carrier_phase")
        if want not in have:
            exc = ConfigError("gps_solution", f"{want!r}: the recording has no such solution "
                              f"(it has: {', '.join(have)})")
            inner = fusion_error_body(exc, prefix=field_prefix if field_prefix is not None
                                      else f"configs[{i}].")
            raise AppError(422, inner["code"], inner["message"], inner["details"])


def list_(db: Database, limit: int, offset: int, sort: str, recording_id: str | None,
          status: str | None, where: Any = None) -> Page[SolutionPublic]:
    """``where``: the access rule (backend.auth.solution_clause) or None = all rows."""
    desc = sort.startswith("-")
    key = sort.lstrip("-")
    if key == "created_at":
        col: Any = Solution.created_at
    elif key == "name":
        col = Solution.name
    elif key.startswith("metrics.") and METRIC_KEY.fullmatch(key[8:]):
        col = _metric_number(db, key[8:])
    else:
        raise AppError(422, "validation_error",
                       f"sort: unknown value {sort!r} (allowed: created_at, name, "
                       "metrics.<key>, each optionally prefixed with '-')",
                       [{"field": "sort", "message": f"unknown value {sort!r}"}])
    with db.session() as s:
        base = select(Solution)
        if where is not None:
            base = base.where(where)
        if recording_id:
            base = base.where(Solution.recording_id == recording_id)
        if status:
            base = base.where(Solution.status == status)
        total = s.scalar(select(func.count()).select_from(base.subquery())) or 0
        order = [col.is_(None), col.desc() if desc else col.asc(), Solution.id]
        rows = s.scalars(base.order_by(*order).limit(limit).offset(offset)).all()
        items = [solution_public(s, r) for r in rows]
    return Page[SolutionPublic](items=items, total=total, limit=limit, offset=offset)


def delete(db: Database, settings: Settings, sol_id: str) -> None:
    with db.session() as s:
        sol = _get(s, sol_id)
        s.execute(update(Job).where(Job.solution_id == sol_id,
                                               Job.status == JobStatus.running)
                  .values(cancel_requested=True))
        forget_shares(s, "solution", [sol_id])
        s.delete(sol)
    try:
        get_store(settings).delete_prefix(keys.result(sol_id))
    except OSError:  # the row is gone: the garbage collector removes the files later
        logging.getLogger(__name__).warning("could not remove the results of %s now", sol_id,
                                            exc_info=True)


def require_succeeded(db: Database, sol_id: str) -> None:
    with db.session() as s:
        sol = _get(s, sol_id)
        if sol.status != JobStatus.succeeded:
            raise AppError(404, "not_found",
                           f"solution {sol_id!r} has no results (status {sol.status})")
