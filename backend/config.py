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
    DEMO: bool = False
    HOST: str = "127.0.0.1"
    PORT: int = 8000
    FRONTEND_DIST: Path | None = None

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
