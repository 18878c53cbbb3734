"""The garbage collector of stored objects: removes what no database row references.

An upload stores its files before its rows are committed, a job stores its tables before it
records success, a delete removes rows before files: a failure between the two steps (the
database or the store gone, a killed process) can leave objects nobody references. They are
invisible through the API (every read goes through a row) and this collector removes them once
they are older than the grace period ``STORAGE_GC_GRACE_S``, which must exceed the longest
upload or job (an object younger than that may belong to one still in progress). It runs in the
API process every ``STORAGE_GC_EVERY_S`` (local folder and bucket alike) and via
``python -m backend gc``. It sits above the store and the jobs: what keeps an object alive
is a database row (recordings, solutions) or a job that is not finished (a sweep's chunks).
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass, field
from typing import Any

from sqlalchemy import select

from backend.db import Database
from backend.jobs.chunks import all_chunk_targets
from backend.models import FINISHED, Job, JobKind, Recording, RecordingFile, Solution
from backend.storage import keys
from backend.storage.factory import get_store

log = logging.getLogger(__name__)


@dataclass
class GcReport:
    removed: list[str] = field(default_factory=list)
    kept_young: int = 0
    aborted_uploads: int = 0


def _referenced(db: Database) -> dict[str, set[str]]:
    with db.session() as s:
        shas = set(s.scalars(select(RecordingFile.sha256).distinct()))
        recs = set(s.scalars(select(Recording.id)))
        sols = set(s.scalars(select(Solution.id)))
        # a chunk's objects live while one of its jobs or a job of its sweep (or autotune, whose
        # batches reuse the same chunk ids) is not finished
        active = list(s.execute(select(Job.target_id, Job.kind)
                                .where(Job.status.not_in(list(FINISHED)))))
    chunks = {target for target, _ in active}
    for target, kind in active:
        if kind in (JobKind.sweep, JobKind.autotune):
            chunks.update(all_chunk_targets(target))
    return {keys.BLOBS: shas, keys.PROCESSED: recs, keys.RESULTS: sols, keys.CHUNKS: chunks}


def _owner(key: str) -> tuple[str, str] | None:
    """(top-level folder, the id that keeps the object) of a key; None when not ours."""
    parts = key.split("/")
    if len(parts) < 2 or parts[0] not in keys.TOP_LEVEL:
        return None
    if parts[0] == keys.BLOBS:
        return (keys.BLOBS, parts[-1]) if len(parts) == 3 else None
    return parts[0], parts[1]


def collect(db: Database, settings: Any, grace_s: float | None = None) -> GcReport:
    """One pass. The referenced ids are read before the listing, so an object stored after
    the read is younger than the grace period and kept."""
    grace = settings.STORAGE_GC_GRACE_S if grace_s is None else grace_s
    store = get_store(settings)
    ref = _referenced(db)
    cutoff = time.time() - grace
    out = GcReport()
    for top in keys.TOP_LEVEL:
        for obj in list(store.iter_objects(top + "/")):
            owner = _owner(obj.key)
            if owner is None or owner[1] in ref[owner[0]]:
                continue
            if obj.modified_s >= cutoff:
                out.kept_young += 1
                continue
            store.delete(obj.key)
            out.removed.append(obj.key)
    out.aborted_uploads = store.abort_stale_uploads(grace)
    if out.removed or out.aborted_uploads:
        log.info("storage gc: removed %d unreferenced objects, aborted %d unfinished uploads",
                 len(out.removed), out.aborted_uploads)
    return out


class StorageCollector:
    """A daemon thread of the API process running ``collect`` every STORAGE_GC_EVERY_S."""

    def __init__(self, db: Database, settings: Any) -> None:
        self.db, self.settings = db, settings
        self.passes = 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, daemon=True, name="storage-gc")
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(self.settings.STORAGE_GC_EVERY_S):
            try:
                collect(self.db, self.settings)
            except Exception:  # the database or the store may be down: next time
                log.warning("storage gc pass failed", exc_info=True)
            self.passes += 1

    def stop(self, timeout_s: float = 5.0) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout_s)
