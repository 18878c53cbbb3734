"""Start-up checks of `python -m backend serve`: a database that is not reachable yet (the
server started before PostgreSQL, a wrong URL) gets a bounded number of attempts with a short,
growing pause and one clear line each, then the command exits; no traceback loop."""

from __future__ import annotations

import sys
import time
from typing import TextIO

from sqlalchemy.exc import DBAPIError, OperationalError

from backend.config import Settings
from backend.db import Database, DatabaseNotAtHeadError, check_at_head

EXIT_NOT_AT_HEAD = 2
EXIT_UNREACHABLE = 3


def _first_line(exc: BaseException) -> str:
    orig = getattr(exc, "orig", None) or exc
    text = str(orig).strip().splitlines()
    return text[0] if text else type(orig).__name__


def wait_for_database(db: Database, settings: Settings, out: TextIO = sys.stderr) -> int | None:
    """None when the database answers and is at the latest migration; else an exit code
    (2: not migrated, 3: not reachable after DB_CONNECT_ATTEMPTS attempts)."""
    url = db.engine.url.render_as_string(hide_password=True)
    n = settings.DB_CONNECT_ATTEMPTS
    for attempt in range(1, n + 1):
        try:
            check_at_head(db.engine)
            return None
        except DatabaseNotAtHeadError as exc:
            print(f"error: {exc}", file=out)
            return EXIT_NOT_AT_HEAD
        except (OperationalError, DBAPIError) as exc:
            pause = settings.DB_CONNECT_BACKOFF_S * 2 ** (attempt - 1)
            more = f"; next attempt in {pause:g} s" if attempt < n else ""
            print(f"database not reachable ({attempt}/{n}): {url}: {_first_line(exc)}{more}",
                  file=out, flush=True)
            db.engine.dispose()
            if attempt < n:
                time.sleep(pause)
    print(f"error: gave up after {n} attempts to reach the database {url}. Is it running, and "
          "is DATABASE_URL right? (DB_CONNECT_ATTEMPTS, DB_CONNECT_BACKOFF_S)", file=out)
    return EXIT_UNREACHABLE
