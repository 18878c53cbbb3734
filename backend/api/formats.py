"""Recording formats: what the core's registry (fusion.formats) declares, for the upload form."""

from __future__ import annotations

from fastapi import APIRouter

from backend import ingest
from backend.auth import public
from backend.schemas import FormatInfo, FormatList

router = APIRouter(tags=["formats"])


@router.get("/formats", response_model=FormatList)
@public
def list_formats() -> FormatList:
    """Every registered format: metadata file, file roles (required or optional, typical
    extensions) and the metadata's other keys (type, default, range or choices, description)."""
    return FormatList(items=[FormatInfo.model_validate(d) for d in ingest.describe_formats()])
