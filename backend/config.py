"""One Settings object, read from the environment (no prefix)."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path
from typing import Literal

from pydantic import Field, field_validator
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
    # --- stored files (README "Several hosts"): empty = the local folder DATA_DIR; or an
    # S3-compatible bucket s3://<bucket>[/<prefix>] (AWS S3, MinIO, Ceph RGW, Garage), where
    # DATA_DIR is then only this host's staging area and read cache
    STORAGE_URL: str = ""
    S3_ENDPOINT_URL: str | None = None  # e.g. http://minio:9000; None = AWS S3
    S3_REGION: str | None = None
    # None: boto3's default chain (AWS_ACCESS_KEY_ID / AWS_SECRET_ACCESS_KEY, profiles, roles)
    S3_ACCESS_KEY_ID: str | None = None
    S3_SECRET_ACCESS_KEY: str | None = None
    S3_MULTIPART_MB: float = Field(default=8.0, ge=5.0)  # part size of multipart uploads
    S3_TIMEOUT_S: float = Field(default=10.0, gt=0)  # connect / read timeout per request
    S3_ATTEMPTS: int = Field(default=3, ge=1)  # attempts per request (boto3 standard retries)
    # this host's read cache of stored objects (DATA_DIR/cache), least recently used pruned
    S3_CACHE_MB: float = Field(default=4096.0, ge=0)
    # the garbage collector of stored objects no database row references (backend.storage_gc)
    STORAGE_GC_GRACE_S: float = Field(default=6 * 3600.0, ge=0)
    STORAGE_GC_EVERY_S: float = Field(default=3600.0, gt=0)
    # sweeps of more configurations than this are split into chunks of this many, run as
    # separate jobs on every worker (0 = never split)
    SWEEP_CHUNK_RUNS: int = Field(default=8, ge=0)
    # autotune's batches of evaluations (backend.jobs.tune): chunks of this many points
    # (0 = never split; 3: a batch of 5, the default four parameters' gradient, in two chunks),
    # only for batches whose measured in-process time would be at least AUTOTUNE_SPLIT_MIN_S
    # seconds (make bench-service on a shared 2-core host: no gain for batches up to 3 s)
    AUTOTUNE_CHUNK_POINTS: int = Field(default=3, ge=0)
    AUTOTUNE_SPLIT_MIN_S: float = Field(default=5.0, ge=0)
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

    @field_validator("STORAGE_URL")
    @classmethod
    def _storage_url(cls, v: str) -> str:
        from backend.storage.factory import parse_storage_url

        v = v.strip()
        if v:
            parse_storage_url(v)
        return v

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
        dirs = [self.DATA_DIR, self.tmp_dir]
        if not self.STORAGE_URL:  # with a bucket, nothing is stored here
            dirs += [self.blobs_dir, self.results_dir, self.processed_dir]
        for d in dirs:
            d.mkdir(parents=True, exist_ok=True)


@lru_cache(maxsize=1)
def get_settings() -> Settings:
    return Settings()
