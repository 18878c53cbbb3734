"""Helpers of the backend tests (imported by name: tests/backend is on sys.path)."""

from __future__ import annotations

from pathlib import Path

from backend.config import Settings


def folder_files(folder: Path, exclude: tuple[str, ...] = ()) -> list[tuple[str, tuple]]:
    """The multipart `files` list of every file of a run folder."""
    return [("files", (p.name, p.read_bytes())) for p in sorted(folder.iterdir())
            if p.is_file() and p.name not in exclude]


def stored_files(settings: Settings) -> list[Path]:
    """Every file under blobs/ and tmp/ (what an upload may leave behind)."""
    out: list[Path] = []
    for d in (settings.blobs_dir, settings.tmp_dir):
        if d.exists():
            out += [p for p in d.rglob("*") if p.is_file()]
    return out
