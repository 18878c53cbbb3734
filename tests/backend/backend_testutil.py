"""Helpers of the backend tests (imported by name: tests/backend is on sys.path)."""

from __future__ import annotations

from pathlib import Path

from backend.config import Settings
from backend.storage import get_store, keys


def folder_files(folder: Path, exclude: tuple[str, ...] = ()) -> list[tuple[str, tuple]]:
    """The multipart `files` list of every file of a run folder."""
    return [("files", (p.name, p.read_bytes())) for p in sorted(folder.iterdir())
            if p.is_file() and p.name not in exclude]


def stored_files(settings: Settings) -> list[Path]:
    """Every stored blob (as its key) and every file under tmp/ (what an upload may leave
    behind), in the local folder or the bucket of STORAGE_URL."""
    out = [Path(o.key) for o in get_store(settings).iter_objects(keys.BLOBS + "/")]
    if settings.tmp_dir.exists():
        out += [p for p in settings.tmp_dir.rglob("*") if p.is_file()]
    return out


def stored_keys(settings: Settings, prefix: str) -> list[str]:
    """The keys of the stored objects under ``prefix`` (``results/<id>/``, ``blobs/``)."""
    return sorted(o.key for o in get_store(settings).iter_objects(prefix))


def storage_env(settings: Settings) -> dict[str, str]:
    """The storage variables of ``settings`` for a worker process the test starts (so that it
    uses the same bucket with TEST_STORAGE=s3)."""
    return {k: str(v) for k, v in settings.model_dump().items()
            if k.startswith(("STORAGE_", "S3_")) and v is not None}
