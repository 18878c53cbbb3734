"""One Settings object, read from the environment (no prefix)."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path
from typing import Literal

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="", extra="ignore", env_file=None)

    DATABASE_URL: str = "sqlite:///./data/app.db"
    DATA_DIR: Path = Path("./data")
    JOB_BACKEND: Literal["local", "celery", "none"] = "local"
    REDIS_URL: str = "redis://127.0.0.1:6379/0"
    WORKERS: int = Field(default=2, ge=0)
    JOB_TIMEOUT_S: float = Field(default=1800.0, gt=0)
    HEARTBEAT_STALE_S: float = Field(default=60.0, gt=0)
    MAX_UPLOAD_MB: float = Field(default=500.0, gt=0)
    # --- limits of one upload (docs/reliability.md); checked while the body streams in ---
    MAX_UPLOAD_FILES: int = Field(default=64, ge=1)
    MAX_NAME_CHARS: int = Field(default=200, ge=1)
    MAX_TAGS: int = Field(default=32, ge=0)
    MAX_TAG_CHARS: int = Field(default=64, ge=1)
    # JSON request bodies and uploaded JSON documents (run.json ...): size and nesting depth
    MAX_JSON_KB: int = Field(default=4096, ge=1)
    MAX_JSON_DEPTH: int = Field(default=64, ge=4)
    # run fusion.pipeline.preprocess at upload (about 1 s for a 12-minute run) so that a
    # recording without PPS, marker, rest phase or GPS overlap is refused with a 422 at once
    UPLOAD_PREPROCESS_CHECK: bool = True
    # bounded retries when the database is not reachable at start (python -m backend serve)
    DB_CONNECT_ATTEMPTS: int = Field(default=5, ge=1)
    DB_CONNECT_BACKOFF_S: float = Field(default=1.0, ge=0)
    DEMO: bool = False
    HOST: str = "127.0.0.1"
    PORT: int = 8000
    FRONTEND_DIST: Path | None = None
    # --- security (docs/security.md) ---
    AUTH_MODE: Literal["local", "accounts"] = "local"
    SECRET_KEY: str = "change-me"
    ADMIN_EMAIL: str | None = None
    ADMIN_PASSWORD: str | None = None
    COOKIE_SECURE: bool = False
    SESSION_TTL_S: float = Field(default=14 * 24 * 3600.0, gt=0)
    CORS_ORIGINS: str = ""

    @property
    def cors_origins(self) -> list[str]:
        return [o.strip() for o in self.CORS_ORIGINS.split(",") if o.strip()]

    @property
    def max_upload_bytes(self) -> int:
        return int(self.MAX_UPLOAD_MB * 1024 * 1024)

    @property
    def blobs_dir(self) -> Path:
        return self.DATA_DIR / "blobs"

    @property
    def tmp_dir(self) -> Path:
        return self.DATA_DIR / "tmp"

    @property
    def results_dir(self) -> Path:
        return self.DATA_DIR / "results"

    @property
    def processed_dir(self) -> Path:
        return self.DATA_DIR / "processed"

    def ensure_dirs(self) -> None:
        for d in (self.DATA_DIR, self.blobs_dir, self.tmp_dir, self.results_dir,
                  self.processed_dir):
            d.mkdir(parents=True, exist_ok=True)


@lru_cache(maxsize=1)
def get_settings() -> Settings:
    return Settings()
