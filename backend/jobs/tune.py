"""Autotune's batches of likelihood evaluations split into chunk jobs on every worker.

``fusion.tuning.autotune`` hands its batches (L-BFGS-B: each point with its n forward steps;
Nelder-Mead: the initial simplex; one point otherwise) to a ``ChunkedEvaluator``. A batch is
split into chunks of ``AUTOTUNE_CHUNK_POINTS`` points (``backend.jobs.chunks``: the same
specs, jobs, Celery group or local workers, reaper and cancel as a sweep's chunks) when

- it has at least 2 points still to evaluate, and
- their estimated in-process time (seconds per evaluation x points) is at least
  ``AUTOTUNE_SPLIT_MIN_S``.

Seconds per evaluation are measured, not guessed: the first point of the first batch is
evaluated here and timed, later estimates are the mean of every evaluation seen (here or in a
chunk). Below the threshold a batch runs here: the chunks' fixed cost (spec objects, job rows,
the poll) is then more than the second worker saves (``make bench-service`` prints both).

Wherever a point is evaluated, it is ``fusion.tuning.autotune.log_likelihoods`` on the
same cached preprocessed recording, so the tuning result is the same.
"""

from __future__ import annotations

import json
import logging
import math
import time
from collections.abc import Callable, Sequence
from typing import Any

from backend.config import Settings
from backend.db import Database
from backend.jobs import chunks
from backend.models import Job
from backend.storage import get_store, keys

log = logging.getLogger(__name__)

CHUNK_KIND = "autotune"
# how often the coordinator looks whether the other workers' chunks are done: a batch lasts
# about a second, a sweep's chunks.WAIT_POLL_S (0.2 s) would be a good part of it
WAIT_POLL_S = 0.02


class ChunkedEvaluator:
    """The ``evaluate_batch`` of an autotune job (see the module's rule)."""

    def __init__(self, db: Database, settings: Settings, job: Job, worker_id: str,
                 progress: Callable[[str, float], None], prep: Any, base: Any, full: bool,
                 max_evaluations: int,
                 run_claimed: Callable[[Database, Settings, str, str], str]) -> None:
        self.db, self.settings, self.job, self.worker_id = db, settings, job, worker_id
        self.progress, self.run_claimed = progress, run_claimed
        self.prep, self.base, self.full = prep, base, full
        self.max_evaluations = max(1, max_evaluations)
        self.n_done = 0  # evaluations done
        self.n_batches = 0
        self.n_split = 0  # batches split into chunks
        self.n_chunks = 0
        self.workers: set[str] = set()
        self._eval_s = 0.0
        self._eval_n = 0

    @property
    def s_per_eval(self) -> float | None:
        return self._eval_s / self._eval_n if self._eval_n else None

    def __call__(self, points: Sequence[dict[str, float]]) -> list[float]:
        self.n_batches += 1
        pts = [dict(p) for p in points]
        out: list[float] = []
        if self.s_per_eval is None:  # measure one evaluation first
            out += self._here(pts[:1])
            pts = pts[1:]
        if pts:
            out += self._split(pts) if self.should_split(len(pts)) else self._here(pts)
        return out

    def should_split(self, n_points: int) -> bool:
        per = self.s_per_eval
        return (self.settings.AUTOTUNE_CHUNK_POINTS > 0 and n_points >= 2 and per is not None
                and per * n_points >= self.settings.AUTOTUNE_SPLIT_MIN_S)

    def _here(self, pts: list[dict[str, float]]) -> list[float]:
        from fusion.tuning.autotune import log_likelihoods

        t0 = time.perf_counter()
        lls = log_likelihoods(self.prep, self.base, pts, full=self.full)
        self._eval_s += time.perf_counter() - t0
        self._eval_n += len(pts)
        self.n_done += len(pts)
        return lls

    def _split(self, pts: list[dict[str, float]]) -> list[float]:
        db, settings, job = self.db, self.settings, self.job
        ranges = chunks.plan(len(pts), self.settings.AUTOTUNE_CHUNK_POINTS)
        payload = {"kind": CHUNK_KIND, "points": pts, "base": self.base.to_dict(),
                   "full": self.full}
        targets = chunks.start(db, settings, job, ranges, payload)
        done0, n = self.n_done, len(pts)

        def report(phase: str, fraction: float) -> None:
            self.progress(phase, (done0 + fraction * n) / self.max_evaluations)

        docs = chunks.run_all(db, settings, job, targets, self.worker_id,
                              report, self.run_claimed,
                              label=f"autotune: {done0}/{self.max_evaluations} evaluations, "
                                    f"batch {self.n_batches}", poll_s=WAIT_POLL_S)
        out: list[float] = []
        for (lo, hi), doc in zip(ranges, docs, strict=True):
            if doc.get("points") != pts[lo:hi] or len(doc.get("log_likelihoods", ())) != hi - lo:
                raise chunks.ChunkFailedError({
                    "code": "internal_error", "details": [],
                    "message": f"an autotune chunk stored the values of other points than "
                               f"those of batch {self.n_batches} (points {lo}..{hi - 1})"})
            out += [float("nan") if v is None else float(v) for v in doc["log_likelihoods"]]
            self._eval_s += float(doc["elapsed_s"])
            self.workers.add(str(doc.get("worker_id", "")))
        self._eval_n += n
        self.n_done += n
        self.n_split += 1
        self.n_chunks += len(targets)
        chunks.forget(db, settings, job.target_id, targets)  # the next batch reuses them
        return out

    def summary(self) -> dict[str, Any] | None:
        """The summary's "chunks" entry (None when no batch was split)."""
        if not self.n_split:
            return None
        return {"n": self.n_chunks, "batches": self.n_split, "workers": sorted(self.workers)}


def run_chunk(settings: Settings, target_id: str, spec: dict[str, Any], prep: Any,
              worker_id: str, progress: Callable[[str, float], None]) -> None:
    """One autotune chunk: the log-likelihoods of points [lo, hi) of its batch, stored for the
    coordinator (``chunks/<target>/rows.json``)."""
    from fusion.config import parse_config
    from fusion.tuning.autotune import log_likelihoods

    base = parse_config(spec["base"])
    pts = [dict(p) for p in spec["points"][int(spec["lo"]):int(spec["hi"])]]
    t0 = time.perf_counter()
    lls: list[float] = []
    for i, p in enumerate(pts):
        progress("autotune chunk", i / len(pts))
        lls += log_likelihoods(prep, base, [p], full=bool(spec["full"]))
    doc = {"points": pts, "log_likelihoods": [v if math.isfinite(v) else None for v in lls],
           "elapsed_s": time.perf_counter() - t0, "worker_id": worker_id}
    get_store(settings).put_bytes(keys.chunk(target_id, "rows.json"), json.dumps(doc).encode())
