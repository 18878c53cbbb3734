"""Comparisons: solutions side by side, the config keys that differ, metrics vs a baseline."""

from __future__ import annotations

from typing import Any

from sqlalchemy import select

from backend.db import Database
from backend.errors import AppError, not_found
from backend.models import Comparison, Solution
from backend.schemas import ComparisonPublic, ComparisonSolution, MetricsRow, MetricsTable


def flatten(d: Any, prefix: str = "") -> dict[str, Any]:
    """{"a": {"b": 1}} -> {"a.b": 1}; lists stay values."""
    if not isinstance(d, dict):
        return {prefix: d} if prefix else {}
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}.{k}" if prefix else str(k)
        if isinstance(v, dict) and v:
            out.update(flatten(v, key))
        else:
            out[key] = v
    return out


def config_differences(configs: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
    flat = {sid: flatten(c) for sid, c in configs.items()}
    keys = sorted(set().union(*[f.keys() for f in flat.values()])) if flat else []
    out: dict[str, dict[str, Any]] = {}
    for k in keys:
        vals = {sid: f.get(k) for sid, f in flat.items()}
        if len({repr(v) for v in vals.values()}) > 1:
            out[k] = vals
    return out


def _num(v: Any) -> float | None:
    if isinstance(v, bool) or not isinstance(v, int | float):
        return None
    return float(v)


def metrics_table(sols: list[Solution], baseline_id: str) -> MetricsTable:
    cols: list[str] = []
    for s in sols:
        for k, v in (s.metrics or {}).items():
            if _num(v) is not None and k not in cols:
                cols.append(k)
    base = next((s for s in sols if s.id == baseline_id), None)
    bvals = {k: _num((base.metrics or {}).get(k)) for k in cols} if base else {}
    rows = []
    for s in sols:
        vals = {k: _num((s.metrics or {}).get(k)) for k in cols}
        delta = {k: (None if vals[k] is None or bvals.get(k) is None
                     else vals[k] - bvals[k])  # type: ignore[operator]
                 for k in cols}
        rows.append(MetricsRow(solution_id=s.id, name=s.name, values=vals,
                               delta_vs_baseline=delta))
    return MetricsTable(columns=cols, rows=rows)


def _public(db: Database, comp: Comparison, keep: set[str] | None = None) -> ComparisonPublic:
    """``keep``: the solution ids that may be shown (access rules, backend.auth); None = all."""
    ids = [i for i in comp.solution_ids if keep is None or i in keep]
    with db.session() as s:
        found = {x.id: x for x in s.scalars(select(Solution).where(Solution.id.in_(ids)))}
    sols = [found[i] for i in comp.solution_ids if i in found]
    return ComparisonPublic(
        id=comp.id, created_at=comp.created_at, baseline_id=comp.baseline_id,
        solutions=[ComparisonSolution(id=x.id, name=x.name, recording_id=x.recording_id,
                                      status=x.status, config=x.config,  # type: ignore[arg-type]
                                      metrics=x.metrics) for x in sols],
        config_differences=config_differences({x.id: x.config for x in sols}),
        metrics=metrics_table(sols, comp.baseline_id),
    )


def create(db: Database, solution_ids: list[str], baseline_id: str | None,
           owner_id: str | None = None) -> ComparisonPublic:
    ids = list(dict.fromkeys(solution_ids))
    baseline = baseline_id or ids[0]
    if baseline not in ids:
        raise AppError(422, "validation_error", "baseline_id: must be one of solution_ids",
                       [{"field": "baseline_id", "message": "must be one of solution_ids"}])
    with db.session() as s:
        known = set(s.scalars(select(Solution.id).where(Solution.id.in_(ids))))
        missing = [i for i in ids if i not in known]
        if missing:
            raise not_found("solution", missing[0])
        comp = Comparison(solution_ids=ids, baseline_id=baseline, owner_id=owner_id)
        s.add(comp)
    return _public(db, comp)


def get(db: Database, comp_id: str, keep: set[str] | None = None) -> ComparisonPublic:
    with db.session() as s:
        comp = s.get(Comparison, comp_id)
    if comp is None:
        raise not_found("comparison", comp_id)
    return _public(db, comp, keep)
