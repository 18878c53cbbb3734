"""Team shares and share links go with the object they share."""

from __future__ import annotations

from collections.abc import Iterable

from sqlalchemy import delete
from sqlalchemy.orm import Session

from backend.models import Share, ShareLink


def forget_shares(s: Session, object_type: str, object_ids: Iterable[str]) -> None:
    """Delete the shares and links of these objects (in the caller's transaction)."""
    ids = list(object_ids)
    if not ids:
        return
    s.execute(delete(Share).where(Share.object_type == object_type,
                                  Share.object_id.in_(ids)))
    s.execute(delete(ShareLink).where(ShareLink.object_type == object_type,
                                      ShareLink.object_id.in_(ids)))
