"""Embedded job backend: worker processes (multiprocessing 'spawn') that claim queued jobs from
the database with a conditional UPDATE, heartbeat, and record a final state.

Workers are woken by the pool's own channel, not by polling: a counting semaphore shared by the
server process and its workers is released once per job queued (``backend.jobs.wakeup.wake``,
called by ``backend.jobs.dispatch.notify`` after the job rows are committed). The database
stays the source of truth: a woken worker still claims with the conditional UPDATE (a spurious
wake-up claims nothing). On PostgreSQL jobs queued by other processes (another server on the
same database, a worker of another host) arrive through LISTEN/NOTIFY (``backend.jobs.pgnotify``):
a thread of the server relays them to the semaphore, a worker of no pool listens itself. A slow
fallback poll (``FALLBACK_POLL_S``) covers SQLite's other processes and any lost notification.

A supervisor thread in the server process restarts dead workers, fails the job of a worker that
died or exceeded its time limit (killing that worker) and queues a new attempt.
"""

from __future__ import annotations

import logging
import multiprocessing as mp
import os
import socket
import threading
import time
from datetime import timedelta
from multiprocessing.process import BaseProcess
from typing import Any

from sqlalchemy import select

from backend.config import Settings
from backend.db import Database
from backend.jobs import state
from backend.jobs.pgnotify import JobListener, is_postgresql, own_senders
from backend.jobs.wakeup import set_waker, wake, waker
from backend.models import Job, JobStatus, utcnow

log = logging.getLogger(__name__)

# the fallback poll only: queued jobs wake a worker at once through the pool's semaphore
FALLBACK_POLL_S = 5.0
SUPERVISE_EVERY_S = 2.0
# temp folders (uploads in progress, job inputs, half-written results) older than this belong to
# a process that died: removed at start and every SWEEP_EVERY_S
STALE_TMP_S = 24 * 3600.0
SWEEP_EVERY_S = 600.0




def worker_id_for(pid: int) -> str:
    return f"local:{socket.gethostname()}:{pid}"


def sweep_stale_temp(settings: Settings, older_than_s: float) -> int:
    """Remove what dead processes left in tmp/ (uploads, job inputs) and the hidden temp folders
    of results/ and processed/, when older than ``older_than_s``. Returns folders removed."""
    import shutil

    cutoff = time.time() - older_than_s
    n = 0
    candidates = [*settings.tmp_dir.glob("*"), *settings.results_dir.glob(".*"),
                  *settings.processed_dir.glob(".*")]
    for d in candidates:
        try:
            if d.stat().st_mtime >= cutoff:
                continue
        except OSError:
            continue
        if d.is_dir():
            shutil.rmtree(d, ignore_errors=True)
        else:
            d.unlink(missing_ok=True)
        n += 1
    return n


def worker_loop(settings: Settings, stop: Any = None, max_jobs: int | None = None,
                parent_pid: int | None = None, wakeup: Any = None,
                poll_s: float = FALLBACK_POLL_S, listener: JobListener | None = None) -> int:
    """Claim and run jobs until ``stop`` is set (or ``max_jobs`` done). Returns jobs run.

    ``wakeup``: the pool's semaphore, released once per queued job; the worker waits on it
    for at most ``poll_s`` before it looks at the database again. ``listener``: a worker of
    no pool on PostgreSQL waits on the jobs channel instead (LISTEN/NOTIFY). With neither, it
    sleeps ``poll_s``.

    ``parent_pid``: the server that spawned this worker; when it is gone (killed with SIGKILL,
    so it could not set ``stop``) the worker exits after its current job instead of living on
    as an orphan that keeps claiming jobs."""
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    from backend.jobs.tasks import run_claimed

    db = Database(settings.DATABASE_URL)
    wid = worker_id_for(os.getpid())
    done = 0
    try:
        while stop is None or not stop.is_set():
            if parent_pid is not None and os.getppid() != parent_pid:
                log.warning("server process %s is gone: worker %s exits", parent_pid, wid)
                break
            try:
                job_id = state.claim_next(db, wid)
            except Exception:
                log.warning("claiming a job failed", exc_info=True)
                job_id = None
            if job_id is None:
                if wakeup is not None:
                    wakeup.acquire(timeout=poll_s)
                elif listener is not None:
                    listener.wait(poll_s)
                elif stop is not None:
                    stop.wait(poll_s)
                else:
                    time.sleep(poll_s)
                continue
            run_claimed(db, settings, job_id, wid)
            done += 1
            if max_jobs is not None and done >= max_jobs:
                break
    finally:
        db.dispose()
        if listener is not None:
            listener.close()
    return done


def _worker_main(settings_doc: dict[str, Any], stop: Any, parent_pid: int | None = None,
                 wakeup: Any = None, poll_s: float = FALLBACK_POLL_S, warm: Any = None) -> None:
    if parent_pid is not None:
        from backend.procwatch import exit_with_parent

        exit_with_parent(parent_pid)
    os.environ["OPENBLAS_NUM_THREADS"] = "1"
    os.environ["OMP_NUM_THREADS"] = "1"
    logging.basicConfig(level=logging.INFO)
    from fusion.warmup import warmup

    warmup()  # the numba kernels loaded (or compiled) before the first job, not during it
    from backend.jobs import tasks  # noqa: F401 - the job code imported before the first job

    if warm is not None:  # the server's readiness counts warm workers
        with warm.get_lock():
            warm.value += 1
    set_waker(wakeup)  # jobs a worker queues (a new attempt, a sweep's parts) wake the others
    worker_loop(Settings(**settings_doc), stop, parent_pid=parent_pid, wakeup=wakeup,
                poll_s=poll_s)


class LocalWorkerPool:
    """N spawned worker processes plus a supervisor thread; queued jobs wake a worker through
    the pool's semaphore (``poll_s``: the fallback poll of the database)."""

    def __init__(self, settings: Settings, n_workers: int | None = None,
                 poll_s: float = FALLBACK_POLL_S) -> None:
        self.settings = settings
        self.n = settings.WORKERS if n_workers is None else n_workers
        self.poll_s = poll_s
        self.ctx = mp.get_context("spawn")
        self.stop_event = self.ctx.Event()
        self.wakeup = self.ctx.Semaphore(0)
        self.warm = self.ctx.Value("i", 0)  # workers that have loaded their kernels (restarts too)
        self.procs: list[BaseProcess] = []
        self.db = Database(settings.DATABASE_URL)
        self._sup_stop = threading.Event()
        self._sup: threading.Thread | None = None
        self._listener: JobListener | None = None  # PostgreSQL: jobs queued elsewhere
        self._listen: threading.Thread | None = None
        self._last_sweep = time.monotonic()

    def _spawn(self) -> BaseProcess:
        p = self.ctx.Process(target=_worker_main, name="fieldrun-worker",
                             args=(self.settings.model_dump(), self.stop_event, os.getpid(),
                                   self.wakeup, self.poll_s, self.warm),
                             daemon=True)
        p.start()
        log.info("started worker pid %s", p.pid)
        return p

    def start(self) -> None:
        try:
            swept = sweep_stale_temp(self.settings, STALE_TMP_S)
            if swept:
                log.info("removed %d temp folders left by dead processes", swept)
        except OSError:
            log.warning("sweeping stale temp folders failed", exc_info=True)
        self._last_sweep = time.monotonic()
        self.procs = [self._spawn() for _ in range(self.n)]
        set_waker(self.wakeup)
        self._sup = threading.Thread(target=self._supervise, daemon=True, name="job-supervisor")
        self._sup.start()
        if is_postgresql(self.settings.DATABASE_URL):
            self._listener = JobListener(self.settings.DATABASE_URL, ignore=own_senders(self.pids))
            self._listen = threading.Thread(target=self._relay, daemon=True, name="job-listener")
            self._listen.start()

    def _relay(self) -> None:
        """Jobs queued by other processes (another API server, a CLI, a worker of another
        host) wake this pool's workers: one semaphore release per announced job."""
        listener = self._listener
        if listener is None:
            return
        while not self._sup_stop.is_set():
            for _ in listener.wait(self.poll_s):
                self.wakeup.release()
        listener.close()

    def warm_workers(self) -> int:
        """Workers started so far that have loaded the job code and the numba kernels."""
        return int(self.warm.value)

    def pids(self) -> list[int]:
        return [p.pid for p in self.procs if p.pid is not None]

    def _supervise(self) -> None:
        while not self._sup_stop.wait(SUPERVISE_EVERY_S):
            try:
                self.supervise_once()
            except Exception:
                log.warning("supervisor pass failed", exc_info=True)

    def supervise_once(self) -> None:
        # 1. jobs running past their time limit: kill the worker, fail the job
        now = utcnow()
        with self.db.session() as s:
            running = list(s.execute(select(Job.id, Job.worker_id, Job.started_at, Job.timeout_s)
                                     .where(Job.status == JobStatus.running)))
        by_wid = {worker_id_for(p.pid): p for p in self.procs if p.pid is not None}
        for job_id, wid, started, timeout_s in running:
            limit = (timeout_s or self.settings.JOB_TIMEOUT_S) + 10.0
            if started is None or now - started < timedelta(seconds=limit) or wid not in by_wid:
                continue
            p = by_wid[wid]
            log.warning("job %s exceeded %.0f s: killing worker %s", job_id, limit, p.pid)
            p.kill()
            p.join(5)
            with self.db.session() as s:
                state.finish(s, job_id, JobStatus.failed,
                             {"code": "timeout", "message": f"job exceeded its time limit of "
                              f"{timeout_s or self.settings.JOB_TIMEOUT_S:g} s", "details": []})
                job = s.get(Job, job_id)
            if job is not None:
                self._discard(job)
        # 2. dead workers: their running jobs are failed and requeued, the worker restarted
        for i, p in enumerate(self.procs):
            if not p.is_alive() and not self.stop_event.is_set():
                wid = worker_id_for(p.pid) if p.pid else None
                if wid:
                    self._fail_jobs_of(wid)
                self.procs[i] = self._spawn()
        # 3. stale heartbeats (any worker, e.g. of a previous server run)
        for old_id, _new in state.recover_stale(self.db, self.settings.HEARTBEAT_STALE_S):
            with self.db.session() as s:
                job = s.get(Job, old_id)
            if job is not None:
                self._discard(job)
        # 4. now and then: temp folders of processes that died long ago
        if time.monotonic() - self._last_sweep > SWEEP_EVERY_S:
            self._last_sweep = time.monotonic()
            sweep_stale_temp(self.settings, STALE_TMP_S)

    def _discard(self, job: Job) -> None:
        from backend.jobs.tasks import discard_partial_outputs

        try:
            discard_partial_outputs(self.settings, job)
        except OSError:
            log.warning("could not remove the partial outputs of job %s", job.id, exc_info=True)

    def _fail_jobs_of(self, wid: str) -> None:
        with self.db.session() as s:
            jobs = list(s.scalars(select(Job).where(Job.status == JobStatus.running,
                                                    Job.worker_id == wid)))
        for job in jobs:
            self._discard(job)  # the worker is dead: nothing writes these any more
            with self.db.session() as s:
                if state.finish(s, job.id, JobStatus.failed,
                                {"code": "worker_lost", "message": f"worker {wid} died",
                                 "details": []}):
                    s.flush()
                    if job.attempt < state.MAX_AUTO_ATTEMPTS:
                        state.new_attempt(s, job)
                        s.commit()
                        wake(1)

    def stop(self, timeout_s: float = 10.0) -> None:
        # the supervisor first: a restart it starts while the server shuts down would spawn a
        # worker whose parent is gone before it has read its arguments (an orphan on a pipe)
        self._sup_stop.set()
        if self._sup is not None:
            self._sup.join(timeout_s)
        self._listener = None  # the relay thread ends after its current wait (<= poll_s)
        self.stop_event.set()
        if waker() is self.wakeup:
            set_waker(None)
        for _ in self.procs:  # idle workers waiting on the semaphore see the stop at once
            self.wakeup.release()
        deadline = time.monotonic() + timeout_s
        for p in self.procs:
            p.join(max(0.1, deadline - time.monotonic()))
        for p in self.procs:
            if p.is_alive():
                p.terminate()
                p.join(5)
        self.db.dispose()
