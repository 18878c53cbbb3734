"""Comparisons of solutions."""

from __future__ import annotations

from fastapi import APIRouter

from backend.api.deps import DbDep, err
from backend.schemas import ComparisonCreate, ComparisonPublic
from backend.store import comparisons as store

router = APIRouter(prefix="/comparisons", tags=["comparisons"])


@router.post("", response_model=ComparisonPublic, status_code=201, responses=err(404, 422))
def create_comparison(body: ComparisonCreate, db: DbDep) -> ComparisonPublic:
    return store.create(db, body.solution_ids, body.baseline_id)


@router.get("/{comp_id}", response_model=ComparisonPublic, responses=err(404))
def get_comparison(comp_id: str, db: DbDep) -> ComparisonPublic:
    return store.get(db, comp_id)
