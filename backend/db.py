"""Engine, session scope and the migration-head check.

SQLite: WAL journal, foreign keys on, a busy timeout, and every transaction opened with
``BEGIN IMMEDIATE`` so that concurrent writers queue on the lock instead of failing with
"database is locked" when a read transaction upgrades to a write (SQLITE_BUSY_SNAPSHOT).
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from sqlalchemy import Engine, create_engine, event
from sqlalchemy.engine import make_url
from sqlalchemy.orm import Session, sessionmaker

SQLITE_BUSY_TIMEOUT_MS = 30_000
PG_CONNECT_TIMEOUT_S = 5
PG_POOL_TIMEOUT_S = 10.0
MIGRATIONS_DIR = Path(__file__).resolve().parent.parent / "migrations"


def _sqlite_setup(engine: Engine) -> None:
    @event.listens_for(engine, "connect")
    def _on_connect(dbapi_conn: Any, _record: Any) -> None:
        # Let SQLAlchemy's events (below) emit BEGIN ourselves instead of pysqlite.
        dbapi_conn.isolation_level = None
        cur = dbapi_conn.cursor()
        cur.execute(f"PRAGMA busy_timeout = {SQLITE_BUSY_TIMEOUT_MS}")
        cur.execute("PRAGMA journal_mode = WAL")
        cur.execute("PRAGMA synchronous = NORMAL")
        cur.execute("PRAGMA foreign_keys = ON")
        cur.close()

    @event.listens_for(engine, "begin")
    def _on_begin(conn: Any) -> None:
        conn.exec_driver_sql("BEGIN IMMEDIATE")


def make_engine(url: str) -> Engine:
    u = make_url(url)
    if u.get_backend_name() == "sqlite":
        if u.database and u.database != ":memory:":
            Path(u.database).parent.mkdir(parents=True, exist_ok=True)
        engine = create_engine(
            url, connect_args={"check_same_thread": False, "timeout": SQLITE_BUSY_TIMEOUT_MS / 1000}
        )
        _sqlite_setup(engine)
        return engine
    # a server that does not answer fails the request after PG_CONNECT_TIMEOUT_S (503) instead
    # of holding it for the operating system's TCP timeout
    args = ({"connect_timeout": PG_CONNECT_TIMEOUT_S}
            if u.get_backend_name() == "postgresql" else {})
    return create_engine(url, pool_pre_ping=True, pool_timeout=PG_POOL_TIMEOUT_S,
                         connect_args=args)


class Database:
    """An engine and its session factory; ``session()`` commits or rolls back."""

    def __init__(self, url: str) -> None:
        self.url = url
        self.engine = make_engine(url)
        self._factory = sessionmaker(self.engine, expire_on_commit=False)

    @contextmanager
    def session(self) -> Iterator[Session]:
        s = self._factory()
        try:
            yield s
            s.commit()
        except BaseException:
            s.rollback()
            raise
        finally:
            s.close()

    def dispose(self) -> None:
        self.engine.dispose()


def alembic_config(url: str) -> Any:
    from alembic.config import Config

    ini = MIGRATIONS_DIR.parent / "alembic.ini"
    cfg = Config(str(ini)) if ini.exists() else Config()
    cfg.set_main_option("script_location", str(MIGRATIONS_DIR))
    cfg.set_main_option("sqlalchemy.url", url.replace("%", "%%"))
    cfg.attributes["database_url"] = url
    return cfg


def upgrade_to_head(url: str) -> None:
    from alembic import command

    command.upgrade(alembic_config(url), "head")


def migration_state(engine: Engine) -> tuple[set[str], set[str]]:
    """(current revisions of the database, head revisions of migrations/)."""
    from alembic.runtime.migration import MigrationContext
    from alembic.script import ScriptDirectory

    script = ScriptDirectory.from_config(alembic_config(str(engine.url)))
    heads = set(script.get_heads())
    with engine.connect() as conn:
        current = set(MigrationContext.configure(conn).get_current_heads())
    return current, heads


class DatabaseNotAtHeadError(RuntimeError):
    pass


def check_at_head(engine: Engine) -> None:
    """Refuse a database that is not at the latest migration, naming the fixing command."""
    current, heads = migration_state(engine)
    if current != heads:
        now = ", ".join(sorted(current)) or "empty (no tables)"
        raise DatabaseNotAtHeadError(
            f"database {engine.url.render_as_string(hide_password=True)} is at revision {now}, "
            f"the code needs {', '.join(sorted(heads))}. Run `make migrate` "
            "(or `alembic upgrade head`, or `python -m backend migrate`) first."
        )
