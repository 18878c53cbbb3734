"""Comparisons of solutions."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Query
from fastapi.responses import HTMLResponse

from backend import auth
from backend.api.auth_sharing import comparison_for_viewer
from backend.api.deps import DbDep, SettingsDep, err, err_json, split_fields
from backend.auth import CurrentUser, Viewer
from backend.report import comparison_report_html
from backend.schemas import ComparisonCreate, ComparisonPublic
from backend.store import comparisons as store

router = APIRouter(prefix="/comparisons", tags=["comparisons"])


@router.post("", response_model=ComparisonPublic, status_code=201, responses=err(404, 422))
def create_comparison(body: ComparisonCreate, p: CurrentUser, db: DbDep) -> ComparisonPublic:
    for sid in dict.fromkeys(body.solution_ids):  # 404 for a solution one may not read
        auth.require(db, p, "solution", sid)
    return store.create(db, body.solution_ids, body.baseline_id, p.user_id)


HTML: dict[int | str, dict[str, Any]] = {200: {"content": {"text/html": {}}}}


def _report(db: DbDep, settings: SettingsDep, ids: list[str], baseline: str | None,
            p: Viewer) -> HTMLResponse:
    for sid in dict.fromkeys(ids):
        auth.require(db, p, "solution", sid)
    return HTMLResponse(comparison_report_html(db, settings, ids, baseline), headers={
        "Content-Disposition": 'attachment; filename="comparison_report.html"'})


@router.get("/report.html", response_class=HTMLResponse, responses={**HTML, **err_json(404, 422)})
def comparison_report_of(
    p: Viewer, db: DbDep, settings: SettingsDep,
    solution_ids: Annotated[str, Query(min_length=1, pattern=r"[^,\s]",
                                       description="comma separated solution ids")],
    baseline_id: str | None = None,
) -> HTMLResponse:
    """A self-contained HTML report comparing solutions (no stored comparison needed)."""
    return _report(db, settings, split_fields(solution_ids) or [], baseline_id, p)


@router.get("/{comp_id}/report.html", response_class=HTMLResponse,
            responses={**HTML, **err_json(404)})
def comparison_report(comp_id: str, p: Viewer, db: DbDep,
                      settings: SettingsDep) -> HTMLResponse:
    """The HTML report of a stored comparison (the solutions the viewer may read)."""
    auth.require(db, p, "comparison", comp_id)
    c = comparison_for_viewer(db, comp_id, settings.AUTH_MODE)
    return _report(db, settings, [s.id for s in c.solutions], c.baseline_id, p)


@router.get("/{comp_id}", response_model=ComparisonPublic, responses=err(404))
def get_comparison(comp_id: str, p: Viewer, db: DbDep, settings: SettingsDep) -> ComparisonPublic:
    auth.require(db, p, "comparison", comp_id)
    return comparison_for_viewer(db, comp_id, settings.AUTH_MODE)
