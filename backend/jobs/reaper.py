"""The job reaper: jobs of lost workers, in every mode. A running job whose heartbeat is older
than ``HEARTBEAT_STALE_S`` is failed (``worker_lost``), its partial outputs removed and its next
attempt queued and dispatched; a thread of the API process runs it all the time."""

from __future__ import annotations

import logging
import threading
from typing import Any

from backend.db import Database
from backend.jobs import state
from backend.jobs.dispatch import notify
from backend.jobs.tasks import HEARTBEAT_EVERY_S, discard_partial_outputs
from backend.models import Job

log = logging.getLogger(__name__)


def reap_interval_s(stale_after_s: float) -> float:
    """How often the reaper looks: a quarter of ``HEARTBEAT_STALE_S`` (at most 15 s, at least
    0.2 s), so a job whose worker died is failed at most ``1.25 x HEARTBEAT_STALE_S`` after its
    last heartbeat, well within the promised 2x."""
    return min(15.0, max(0.2, stale_after_s / 4.0))


def reap_once(db: Database, settings: Any) -> list[tuple[str, str | None]]:
    """One pass: fail running jobs with a stale heartbeat (``worker_lost``), queue their next
    attempt, remove their partial outputs and, with Celery, send the new attempts to the
    broker. Safe to run in several processes at once (every transition is conditional)."""
    out = state.recover_stale(db, settings.HEARTBEAT_STALE_S)
    for old_id, _new in out:
        with db.session() as s:
            job = s.get(Job, old_id)
        if job is not None:
            try:
                discard_partial_outputs(settings, job)
            except OSError:
                log.warning("could not remove the partial outputs of job %s", old_id,
                            exc_info=True)
        log.warning("job %s lost its worker (no heartbeat for %g s): failed, new attempt %s",
                    old_id, settings.HEARTBEAT_STALE_S, _new)
    notify(settings, [new for _old, new in out if new is not None])
    return out


class JobReaper:
    """A daemon thread of the API process that runs ``reap_once`` every
    ``reap_interval_s(HEARTBEAT_STALE_S)`` (local pool and Celery alike; in the local mode the
    pool's supervisor does the same for its own workers)."""

    def __init__(self, db: Database, settings: Any) -> None:
        self.db = db
        self.settings = settings
        self.interval_s = reap_interval_s(settings.HEARTBEAT_STALE_S)
        if settings.HEARTBEAT_STALE_S < 2 * HEARTBEAT_EVERY_S:
            log.warning("HEARTBEAT_STALE_S=%g s is less than twice the workers' heartbeat "
                        "interval (%g s): running jobs may be taken for lost",
                        settings.HEARTBEAT_STALE_S, HEARTBEAT_EVERY_S)
        self.passes = 0
        self.reaped: list[tuple[str, str | None]] = []
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, daemon=True, name="job-reaper")
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(self.interval_s):
            try:
                self.reaped += reap_once(self.db, self.settings)
            except Exception:  # the database may be down for a while: try again next time
                log.warning("job reaper pass failed", exc_info=True)
            self.passes += 1

    def stop(self, timeout_s: float = 5.0) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout_s)
