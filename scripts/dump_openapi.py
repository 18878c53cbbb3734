"""Write the backend's OpenAPI document to frontend/src/api/openapi.json.

The frontend's generated types (frontend/src/api/schema.d.ts, `npm run gen:api`) are made from
this file; tests/backend/test_openapi_snapshot.py fails when it is out of date.

The app is built on a throw-away SQLite database in a temporary directory (tables created from
the models, no migrations), so no real database or data directory is touched.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_OUT = ROOT / "frontend" / "src" / "api" / "openapi.json"

if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))


def openapi_document() -> dict[str, Any]:
    """The OpenAPI document of create_app() with fixed, database-free settings."""
    from backend.config import Settings
    from backend.db import Database
    from backend.main import create_app
    from backend.models import Base

    with tempfile.TemporaryDirectory(prefix="openapi-") as tmp:
        tmp_path = Path(tmp)
        settings = Settings(
            DATABASE_URL=f"sqlite:///{tmp_path / 'openapi.db'}", DATA_DIR=tmp_path / "data",
            JOB_BACKEND="none", WORKERS=0, AUTH_MODE="local",
            FRONTEND_DIST=tmp_path / "no-frontend",
        )
        db = Database(settings.DATABASE_URL)
        try:
            Base.metadata.create_all(db.engine)  # AUTH_MODE=local creates its user at start
            doc = create_app(settings, db, check_migrations=False).openapi()
        finally:
            db.dispose()
    return doc


def render(doc: dict[str, Any]) -> str:
    """The file text: sorted keys, indent 1, trailing newline (stable diffs)."""
    return json.dumps(doc, sort_keys=True, indent=1, ensure_ascii=False) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("-o", "--out", type=Path, default=DEFAULT_OUT,
                   help=f"output file (default {DEFAULT_OUT.relative_to(ROOT)})")
    args = p.parse_args(argv)
    text = render(openapi_document())
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text, encoding="utf-8")
    print(f"wrote {args.out} ({len(text)} bytes)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
