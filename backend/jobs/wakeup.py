"""The local pool's wake-up channel: a counting semaphore shared by the server process and its
workers, released once per queued job (``backend.jobs.local`` sets it, ``backend.jobs.dispatch``
releases it). Without a pool in this process ``wake`` does nothing: the workers' fallback poll
finds the jobs."""

from __future__ import annotations

from typing import Any

_waker: Any = None  # this process's end of its pool's semaphore (server or worker)


def set_waker(sem: Any) -> None:
    global _waker
    _waker = sem


def waker() -> Any:
    return _waker


def wake(n_jobs: int) -> None:
    """Tell the local workers that ``n_jobs`` jobs were queued (no-op without a pool here)."""
    sem = _waker
    if sem is None:
        return
    for _ in range(max(0, n_jobs)):
        sem.release()
