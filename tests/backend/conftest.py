"""Fixtures: a real database (SQLite file; PostgreSQL when TEST_POSTGRES_URL is set, in a
unique schema per test session), migrated with Alembic; a data dir per test; the app."""

from __future__ import annotations

import os
import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest
import sqlalchemy as sa
from fastapi.testclient import TestClient
from field_data import field_data_path
from s3_server import MotoServer

from backend.config import Settings
from backend.db import Database, upgrade_to_head
from backend.main import create_app
from backend.models import Base

PG_SKIP = "TEST_POSTGRES_URL not set: PostgreSQL tests skipped"


def _with_search_path(url: str, schema: str) -> str:
    sep = "&" if "?" in url else "?"
    return f"{url}{sep}options=-csearch_path%3D{schema}"


class PgSchemas:
    """Creates unique schemas in the TEST_POSTGRES_URL database and drops them at the end."""

    def __init__(self, base_url: str) -> None:
        self.base_url = base_url
        self.engine = sa.create_engine(base_url, isolation_level="AUTOCOMMIT")
        self.created: list[str] = []

    def new(self) -> str:
        schema = f"t_{uuid.uuid4().hex[:12]}"
        with self.engine.connect() as c:
            c.execute(sa.text(f'CREATE SCHEMA "{schema}"'))
        self.created.append(schema)
        return _with_search_path(self.base_url, schema)

    def drop_all(self) -> None:
        with self.engine.connect() as c:
            for s in self.created:
                c.execute(sa.text(f'DROP SCHEMA IF EXISTS "{s}" CASCADE'))
        self.engine.dispose()


@pytest.fixture(scope="session")
def pg_schemas() -> Iterator[PgSchemas | None]:
    base = os.environ.get("TEST_POSTGRES_URL")
    if not base:
        yield None
        return
    pg = PgSchemas(base)
    yield pg
    pg.drop_all()


@pytest.fixture(scope="session")
def empty_db_url_factory(tmp_path_factory: pytest.TempPathFactory, pg_schemas: PgSchemas | None):
    """f(kind) -> URL of a new, empty database of that kind ('sqlite' | 'postgresql')."""

    def make(kind: str) -> str:
        if kind == "sqlite":
            d = tmp_path_factory.mktemp("sqlite")
            return f"sqlite:///{d / 'app.db'}"
        if pg_schemas is None:
            pytest.skip(PG_SKIP)
        return pg_schemas.new()

    return make


@pytest.fixture(scope="session", params=["sqlite", pytest.param("postgresql",
                                                                 marks=pytest.mark.postgres)])
def db_url(request: pytest.FixtureRequest, empty_db_url_factory) -> str:
    """A migrated database (one per backend and test session)."""
    url = empty_db_url_factory(request.param)
    upgrade_to_head(url)
    return url


@pytest.fixture
def db(db_url: str) -> Iterator[Database]:
    database = Database(db_url)
    yield database
    # isolation between tests: empty every table (children first)
    with database.session() as s:
        for table in reversed(Base.metadata.sorted_tables):
            s.execute(table.delete())
    database.dispose()


@pytest.fixture(scope="session")
def s3_server() -> Iterator[MotoServer]:
    """moto's S3 server on a free loopback port for the test session."""
    server = MotoServer().start()
    yield server
    server.stop()


def s3_settings_env(server: MotoServer) -> dict[str, str]:
    """A new bucket (created) on ``server`` as the settings' STORAGE_URL and credentials."""
    env = server.settings_env()
    from backend.storage.factory import get_store
    from backend.storage.s3 import S3Store

    store = get_store(Settings(**env))
    assert isinstance(store, S3Store)
    store.ensure_bucket()
    return env


@pytest.fixture
def settings(db_url: str, tmp_path: Path, request: pytest.FixtureRequest) -> Settings:
    """TEST_STORAGE=s3 (make test-s3): every API test stores its files in a new bucket of a
    moto server instead of the data folder."""
    extra: dict[str, str] = {}
    if os.environ.get("TEST_STORAGE") == "s3":
        extra = s3_settings_env(request.getfixturevalue("s3_server"))
    return Settings(DATABASE_URL=db_url, DATA_DIR=tmp_path / "data", JOB_BACKEND="none",
                    WORKERS=0, MAX_UPLOAD_MB=50, FRONTEND_DIST=tmp_path / "no-frontend",
                    **extra)


@pytest.fixture
def client(settings: Settings, db: Database) -> Iterator[TestClient]:
    with TestClient(create_app(settings, db)) as c:
        yield c


@pytest.fixture(scope="session")
def sample_dir() -> Path:
    return field_data_path("samples", "theresienwiese-1998", "run.json").parent


@pytest.fixture(scope="session")
def sim_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A short simulated recording (fusion.simulate), seeded."""
    from fusion.simulate import SimParams, simulate_run

    out = tmp_path_factory.mktemp("sim") / "sim-run"
    simulate_run(out, SimParams(seed=11, duration_s=300.0, rest0_s=150.0, rest1_s=20.0))
    return out
