"""Is the server ready to take work? Its job workers and its upload-check processes are warm:
imports done and numba kernels loaded (``fusion.warmup``), so the first upload and the first
solution after a start pay for neither. ``GET /ready`` answers 503 (with Retry-After) until
then; ``GET /health`` only says the process and its database answer. A server without local
workers (Celery mode, tests) waits for its check processes only."""

from __future__ import annotations

from concurrent.futures import Future
from dataclasses import dataclass, field
from typing import Protocol


class WarmCount(Protocol):
    n: int

    def warm_workers(self) -> int: ...


@dataclass
class Readiness:
    pool: WarmCount | None = None  # the local job workers (backend.jobs.local.LocalWorkerPool)
    checks: list[Future[bool]] = field(default_factory=list)  # ingest.warm_check_pool

    def state(self) -> tuple[bool, int, int, int, int]:
        """(ready, warm workers, workers, warm check processes, check processes)."""
        n_workers = self.pool.n if self.pool is not None else 0
        warm_workers = min(n_workers, self.pool.warm_workers()) if self.pool is not None else 0
        warm_checks = sum(1 for f in self.checks if f.done() and f.exception() is None)
        failed = any(f.done() and f.exception() is not None for f in self.checks)
        # a check process that failed to warm is not waited for: uploads fall back to checking
        # in the server (ingest.check_recording)
        ready = warm_workers >= n_workers and (failed or warm_checks >= len(self.checks))
        return ready, warm_workers, n_workers, warm_checks, len(self.checks)
