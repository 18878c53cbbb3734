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


def test_0005_keeps_tokens_and_a_downgrade_ends_tokens_with_an_expiry(empty_url: str) -> None:
    """0004 -> 0005: existing tokens get no expiry; 0005 -> 0004: invitations and reset links
    go, and a token that had an expiry is revoked (the old schema could not end it)."""
    cfg = alembic_config(empty_url)
    command.upgrade(cfg, "0004")
    engine = sa.create_engine(empty_url)
    now = "2026-12-17 07:00:00+00:00"
    with engine.begin() as c:
        c.execute(sa.text("INSERT INTO users (id, email, is_admin, disabled, created_at) "
                          "VALUES ('u1', 'a@example.org', false, false, :t)"), {"t": now})
        for tid in ("t1", "t2"):
            c.execute(sa.text("INSERT INTO api_tokens (id, user_id, name, token_sha256, "
                              "read_only, created_at) VALUES (:i, 'u1', 'x', :h, false, :t)"),
                      {"i": tid, "h": tid * 32, "t": now})
    command.upgrade(cfg, "0005_accounts_round_two")
    with engine.begin() as c:
        assert c.execute(sa.text("SELECT expires_at FROM api_tokens")).all() == [(None,), (None,)]
        c.execute(sa.text("UPDATE api_tokens SET expires_at = :t WHERE id = 't2'"),
                  {"t": "2027-01-01 00:00:00+00:00"})
        c.execute(sa.text("INSERT INTO teams (id, name, owner_id, created_at) "
                          "VALUES ('team1', 'crew', 'u1', :t)"), {"t": now})
        c.execute(sa.text("INSERT INTO team_invitations (id, team_id, email, invited_by, "
                          "created_at, expires_at) VALUES ('i1', 'team1', 'b@example.org', "
                          "'u1', :t, :t)"), {"t": now})
    assert {"team_invitations", "password_resets"} <= set(sa.inspect(engine).get_table_names())
    command.downgrade(cfg, "0004")
    tables = set(sa.inspect(engine).get_table_names())
    assert not {"team_invitations", "password_resets"} & tables
    with engine.begin() as c:
        rows = dict(c.execute(sa.text("SELECT id, revoked_at IS NOT NULL FROM api_tokens")).all())
    assert rows == {"t1": False, "t2": True}
    assert "expires_at" not in {col["name"] for col in sa.inspect(engine).get_columns("api_tokens")}
    command.upgrade(cfg, "head")
    engine.dispose()
