"""docker-compose.yml (Docker does not run in CI): parsed, and its wiring checked: a MinIO
service with a healthcheck, the bucket made before the API and the workers start, both
configured for the bucket through the variables, no volume shared between them."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from backend.config import Settings

COMPOSE = Path(__file__).resolve().parents[2] / "docker-compose.yml"


def _compose() -> dict[str, Any]:
    doc: dict[str, Any] = yaml.safe_load(COMPOSE.read_text())
    return doc


def test_minio_with_healthcheck_and_the_bucket_made_first() -> None:
    svc = _compose()["services"]
    minio = svc["minio"]
    assert minio["image"].startswith("minio/") and minio["command"][0] == "server"
    assert "mc ready local" in " ".join(minio["healthcheck"]["test"])
    assert any(v.endswith(":/data") for v in minio["volumes"])
    migrate = svc["migrate"]
    assert "python -m backend init-storage" in " ".join(migrate["command"])
    assert migrate["depends_on"]["minio"]["condition"] == "service_healthy"
    for name in ("api", "worker"):
        deps = svc[name]["depends_on"]
        assert deps["migrate"]["condition"] == "service_completed_successfully"
        assert deps["minio"]["condition"] == "service_healthy"


def test_api_and_workers_use_the_bucket_and_share_no_folder() -> None:
    svc = _compose()["services"]
    for name in ("api", "worker", "migrate"):
        env = svc[name]["environment"]
        assert env["STORAGE_URL"].startswith("s3://")
        assert env["S3_ENDPOINT_URL"] == "http://minio:9000"
        assert {"S3_ACCESS_KEY_ID", "S3_SECRET_ACCESS_KEY", "S3_REGION"} <= set(env)
        assert "volumes" not in svc[name], f"{name} mounts a volume"
    assert svc["worker"]["command"][:3] == ["celery", "-A", "backend.jobs.celery_app"]
    # the variables are the Settings' own and valid (the ${...} defaults substituted)
    env = dict(svc["api"]["environment"])
    env["STORAGE_URL"] = "s3://fieldrun/files"
    cfg = Settings(**{k: v for k, v in env.items() if k in Settings.model_fields
                      and "${" not in str(v)})
    assert cfg.STORAGE_URL == "s3://fieldrun/files" and cfg.JOB_BACKEND == "celery"
    assert set(_compose()["volumes"]) == {"pgdata", "redisdata", "objects"}
