"""Comparisons of solutions."""

from __future__ import annotations

from fastapi import APIRouter

from backend import auth
from backend.api.auth_sharing import comparison_for_viewer
from backend.api.deps import DbDep, SettingsDep, err
from backend.auth import CurrentUser, Viewer
from backend.schemas import ComparisonCreate, ComparisonPublic
from backend.store import comparisons as store

router = APIRouter(prefix="/comparisons", tags=["comparisons"])


@router.post("", response_model=ComparisonPublic, status_code=201, responses=err(404, 422))
def create_comparison(body: ComparisonCreate, p: CurrentUser, db: DbDep) -> ComparisonPublic:
    for sid in dict.fromkeys(body.solution_ids):  # 404 for a solution one may not read
        auth.require(db, p, "solution", sid)
    return store.create(db, body.solution_ids, body.baseline_id, p.user_id)


@router.get("/{comp_id}", response_model=ComparisonPublic, responses=err(404))
def get_comparison(comp_id: str, p: Viewer, db: DbDep, settings: SettingsDep) -> ComparisonPublic:
    auth.require(db, p, "comparison", comp_id)
    return comparison_for_viewer(db, comp_id, settings.AUTH_MODE)
