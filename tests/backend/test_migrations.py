"""Alembic: upgrade from empty, `alembic check` against the models, downgrade, refuse not-head."""

from __future__ import annotations

import pytest
import sqlalchemy as sa
from alembic import command

from backend.config import Settings
from backend.db import Database, DatabaseNotAtHeadError, alembic_config, check_at_head
from backend.main import create_app
from backend.models import Base


@pytest.fixture(params=["sqlite", pytest.param("postgresql", marks=pytest.mark.postgres)])
def empty_url(request: pytest.FixtureRequest, empty_db_url_factory) -> str:
    return empty_db_url_factory(request.param)


def test_upgrade_check_downgrade(empty_url: str) -> None:
    cfg = alembic_config(empty_url)
    command.upgrade(cfg, "head")
    command.check(cfg)  # raises when the models and the migrated schema differ
    engine = sa.create_engine(empty_url)
    tables = set(sa.inspect(engine).get_table_names())
    assert {t.name for t in Base.metadata.sorted_tables} <= tables
    command.downgrade(cfg, "base")
    assert set(sa.inspect(engine).get_table_names()) <= {"alembic_version"}
    command.upgrade(cfg, "head")
    engine.dispose()


def test_app_refuses_unmigrated_database(empty_url: str, tmp_path) -> None:
    db = Database(empty_url)
    with pytest.raises(DatabaseNotAtHeadError, match="alembic upgrade head"):
        check_at_head(db.engine)
    settings = Settings(DATABASE_URL=empty_url, DATA_DIR=tmp_path)
    with pytest.raises(DatabaseNotAtHeadError, match="make migrate"):
        create_app(settings, db)
    db.dispose()


def test_cli_check_and_migrate(empty_url: str, monkeypatch: pytest.MonkeyPatch) -> None:
    from backend.cli import main

    monkeypatch.setenv("DATABASE_URL", empty_url)
    assert main(["check"]) == 2
    assert main(["migrate"]) == 0
    assert main(["check"]) == 0
