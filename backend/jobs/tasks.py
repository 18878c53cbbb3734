"""The task functions: what a job does. The local workers and the Celery worker run these same
functions; nothing here imports the API routes.

    execute(db, settings, job_id, worker_id)   claim + run (Celery, tests)
    run_claimed(db, settings, job_id, worker_id)  run a job this worker has claimed
"""

from __future__ import annotations

import logging
import os
import shutil
import subprocess
import threading
import time
import traceback
import uuid
from collections.abc import Callable
from functools import lru_cache
from pathlib import Path
from typing import Any

from sqlalchemy import select, update

from backend import blobs
from backend.config import Settings
from backend.db import Database
from backend.errors import fusion_error_body
from backend.jobs import chunks, state, tune
from backend.models import Job, JobKind, JobStatus, Recording, RecordingFile, Solution, Sweep
from backend.results import json_safe, store_tables
from backend.storage import get_store, keys

log = logging.getLogger(__name__)

HEARTBEAT_EVERY_S = 5.0
PROGRESS_WRITE_EVERY_S = 0.5
TRUTH_FILE = "truth.csv"


class JobCancelledError(Exception):
    pass


class JobTimeoutError(Exception):
    pass


@lru_cache(maxsize=1)
def code_version() -> str:
    """fusion.__version__ plus the git commit of the checkout when there is one."""
    import fusion

    v = fusion.__version__
    try:
        sha = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=Path(fusion.__file__).parent,
            capture_output=True, text=True, timeout=5, check=False,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        sha = ""
    return f"{v}+g{sha}" if sha else v


class Progress:
    """The progress callback handed to fusion: records phase/fraction (throttled), checks the
    cancel flag and the timeout; raises JobCancelledError / JobTimeoutError to stop it."""

    def __init__(self, db: Database, job_id: str, worker_id: str, timeout_s: float | None,
                 lo: float = 0.0, hi: float = 1.0) -> None:
        self.db, self.job_id, self.worker_id = db, job_id, worker_id
        self.deadline = time.monotonic() + timeout_s if timeout_s else None
        self.timeout_s = timeout_s
        self.lo, self.hi = lo, hi
        self._last_write = 0.0
        self._last_phase: str | None = None

    def scaled(self, lo: float, hi: float) -> Progress:
        p = Progress(self.db, self.job_id, self.worker_id, None, lo, hi)
        p.deadline, p.timeout_s = self.deadline, self.timeout_s
        return p

    def __call__(self, phase: str, fraction: float) -> None:
        if self.deadline is not None and time.monotonic() > self.deadline:
            raise JobTimeoutError(f"job exceeded its time limit of {self.timeout_s:g} s")
        now = time.monotonic()
        if phase == self._last_phase and now - self._last_write < PROGRESS_WRITE_EVERY_S:
            return
        self._last_write, self._last_phase = now, phase
        frac = self.lo + (self.hi - self.lo) * min(1.0, max(0.0, float(fraction)))
        if state.heartbeat(self.db, self.job_id, self.worker_id, phase, frac):
            raise JobCancelledError("cancelled on request")


class _Heartbeat(threading.Thread):
    """Keeps heartbeat_at fresh while the task computes between progress reports."""

    def __init__(self, db: Database, job_id: str, worker_id: str) -> None:
        super().__init__(daemon=True, name=f"heartbeat-{job_id[:8]}")
        self.db, self.job_id, self.worker_id = db, job_id, worker_id
        self.stop = threading.Event()

    def run(self) -> None:
        while not self.stop.wait(HEARTBEAT_EVERY_S):
            try:
                state.heartbeat(self.db, self.job_id, self.worker_id)
            except state.JobLostError:
                return
            except Exception:  # database briefly unavailable: try again later
                log.warning("heartbeat of job %s failed", self.job_id, exc_info=True)


def materialise(db: Database, settings: Settings, recording_id: str,
                job_id: str | None = None) -> Path:
    """Lay the recording's files out under their original names in a temp folder
    (tmp/job-<job id>-<random>, so that the folder of a killed job can be found again)."""
    with db.session() as s:
        files = list(s.execute(select(RecordingFile.name, RecordingFile.sha256)
                               .where(RecordingFile.recording_id == recording_id)))
    settings.tmp_dir.mkdir(parents=True, exist_ok=True)
    d = settings.tmp_dir / f"job-{job_id or 'none'}-{uuid.uuid4().hex}"
    d.mkdir()
    store = get_store(settings)
    for name, sha in files:
        src = blobs.local_path(store, sha)
        try:
            os.link(src, d / name)
        except OSError:
            shutil.copyfile(src, d / name)
    return d


def _load_and_preprocess(run_dir: Path, progress: Callable[[str, float], None]) -> Any:
    from fusion.formats import load_recording, preprocess

    progress("load", 0.0)
    names = {p.name: p.name for p in run_dir.iterdir()}
    rec = load_recording(run_dir, names)
    return preprocess(rec, progress=progress)


PREPROCESSED_CACHE = "preprocessed.pkl"


def cache_path(processed_dir: Path, recording_id: str) -> Path:
    """Where a recording's preprocessed inputs are kept (the upload check writes them there,
    the processing job keeps them, the solve / sweep jobs read them)."""
    return processed_dir / recording_id / PREPROCESSED_CACHE


def cache_key(recording_id: str) -> str:
    """The store key of a recording's preprocessed inputs."""
    return keys.processed(recording_id, PREPROCESSED_CACHE)


def write_preprocessed(path: Path, pre: Any) -> None:
    """Keep a preprocessed recording (written by the service only, under DATA_DIR; tagged with
    the fusion version so that a new core recomputes it); atomic."""
    import pickle

    from fusion import __version__

    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(f".tmp-{uuid.uuid4().hex}")
    with tmp.open("wb") as fh:
        pickle.dump({"fusion_version": __version__, "pre": pre}, fh,
                    protocol=pickle.HIGHEST_PROTOCOL)
    os.replace(tmp, path)


def _write_cache(settings: Settings, recording_id: str, pre: Any) -> None:
    tmp = settings.tmp_dir / f"cache-{uuid.uuid4().hex}" / PREPROCESSED_CACHE
    try:
        write_preprocessed(tmp, pre)
        get_store(settings).put_file(cache_key(recording_id), tmp, move=True)
    finally:
        shutil.rmtree(tmp.parent, ignore_errors=True)


def _read_cache(settings: Settings, recording_id: str) -> Any | None:
    import pickle

    from fusion import __version__

    try:
        path = get_store(settings).local_path(cache_key(recording_id))
    except FileNotFoundError:
        return None
    try:
        with path.open("rb") as fh:
            doc = pickle.load(fh)  # noqa: S301 - our own file under DATA_DIR
    except (OSError, pickle.UnpicklingError, EOFError, AttributeError, ImportError):
        return None
    if not isinstance(doc, dict) or doc.get("fusion_version") != __version__:
        return None
    return doc.get("pre")


def _process(db: Database, settings: Settings, job: Job, progress: Progress) -> None:
    """The recording's series and report. The upload check's preprocessing is the result when
    it is there (same core version); else the files are preprocessed now (a retry after the
    cache was removed, an upload with UPLOAD_PREPROCESS_CHECK=0, a newer core)."""
    pre = _read_cache(settings, job.recording_id)
    if pre is None:
        run_dir = materialise(db, settings, job.recording_id, job.id)
        try:
            pre = _load_and_preprocess(run_dir, progress.scaled(0.0, 0.9))
        finally:
            shutil.rmtree(run_dir, ignore_errors=True)
    progress("write", 0.92)
    series = {name: cols for name, cols in pre.series.items() if cols}
    store_tables(get_store(settings), keys.processed(job.recording_id), series,
                 _work_dir(settings, job))  # replaces the folder: the cache goes in after it
    _write_cache(settings, job.recording_id, pre)
    report = json_safe(pre.report)
    rec_info = report.get("recording", {}) if isinstance(report, dict) else {}
    with db.session() as s:
        if not state.finish(s, job.id, JobStatus.succeeded, worker_id=progress.worker_id):
            raise state.JobLostError(job.id)
        s.execute(update(Recording).where(Recording.id == job.recording_id).values(
            report=report, series_names=sorted(series),
            duration_s=rec_info.get("duration_s"), start_t_gps_s=rec_info.get("start_t_gps_s"),
        ))


def _solve(db: Database, settings: Settings, job: Job, progress: Progress) -> None:
    from fusion.pipeline import parse_config, solve, trajectory_columns

    assert job.solution_id is not None
    with db.session() as s:
        sol_row = s.get(Solution, job.solution_id)
        if sol_row is None:
            raise state.JobLostError(job.id)
        config_doc = dict(sol_row.config)
    cfg = parse_config(config_doc)
    pre, truth = _preprocessed_inputs(db, settings, job, progress, share=0.3)
    sol = solve(pre, cfg, truth=truth, progress=progress.scaled(0.3, 0.95))
    progress("write", 0.96)
    tables: dict[str, Any] = {"series": sol.series, "gps": sol.gps,
                              "innovations": sol.innovations}
    for which in ("fused", "ins"):
        tables[f"trajectory_{which}"] = trajectory_columns(sol, which=which)
    store_tables(get_store(settings), keys.result(job.solution_id), tables,
                 _work_dir(settings, job))
    metrics = json_safe(sol.metrics)
    with db.session() as s:
        if not state.finish(s, job.id, JobStatus.succeeded, worker_id=progress.worker_id):
            raise state.JobLostError(job.id)
        s.execute(update(Solution).where(Solution.id == job.solution_id).values(metrics=metrics))


def _preprocessed_inputs(db: Database, settings: Settings, job: Job, progress: Progress,
                         share: float = 0.2) -> tuple[Any, Any]:
    """The cached preprocessed recording (recomputed from the files when absent, reporting
    progress up to ``share``) and its truth (or None). A cached recording is not laid out
    again: the truth is read from its blob."""
    from fusion.io.truth import read_truth_csv
    from fusion.pipeline import load_truth

    pre = _read_cache(settings, job.recording_id)
    if pre is not None:
        with db.session() as s:
            sha = s.scalar(select(RecordingFile.sha256).where(
                RecordingFile.recording_id == job.recording_id,
                RecordingFile.name == TRUTH_FILE))
        truth = (read_truth_csv(blobs.local_path(get_store(settings), sha), TRUTH_FILE)
                 if sha else None)
        return pre, truth
    run_dir = materialise(db, settings, job.recording_id, job.id)
    try:  # processed by an older core, or the cache was removed
        pre = _load_and_preprocess(run_dir, progress.scaled(0.0, share))
        truth = load_truth(run_dir / TRUTH_FILE) if (run_dir / TRUTH_FILE).exists() else None
    finally:
        shutil.rmtree(run_dir, ignore_errors=True)
    return pre, truth


def _sweep_summary(res: Any) -> dict[str, Any]:
    """The figures a sweep list shows: counts and the best row by RMS and by likelihood."""
    best: dict[str, Any] = {}
    for metric in ("horizontal_rms_m", "log_likelihood"):
        try:
            row = res.best(metric)
        except ValueError:  # no row has a value of this metric
            continue
        best[metric] = {"index": row.index, "value": row.metrics[metric], "values": row.values}
    return json_safe({"n_runs": len(res.rows), "n_failed": sum(r.metrics is None
                                                               for r in res.rows),
                      "reference": res.reference, "params": list(res.params),
                      "elapsed_s": res.elapsed_s, "best": best})


def _tune_summary(res: Any) -> dict[str, Any]:
    return json_safe({
        "params": list(res.params), "values_before": res.values_before, "values": res.values,
        "log_likelihood_before": res.log_likelihood_before,
        "log_likelihood_after": res.log_likelihood_after, "n_evaluations": res.n_evaluations,
        "n_batches": res.n_batches,
        "at_bound": list(res.at_bound), "elapsed_s": res.elapsed_s,
        "horizontal_rms_m_before": res.metrics_before.get("horizontal_rms_m"),
        "horizontal_rms_m_after": res.metrics_after.get("horizontal_rms_m")})


def _sweep(db: Database, settings: Settings, job: Job, progress: Progress) -> None:
    """A sweep (fusion.tuning.sweep) or an autotune run (fusion.tuning.autotune) of the Sweep
    row ``job.target_id``; the result JSON and a summary are written with the job's finish."""
    from fusion.tuning import parse_sweep, sweep

    spec: dict[str, Any] | None
    with db.session() as s:
        row = s.get(Sweep, job.target_id)
        spec = dict(row.spec) if row is not None else None
    if spec is None:  # a chunk of a sweep split over the workers, or a deleted sweep
        chunk = chunks.read_spec(settings, job.target_id)
        if chunk is None:
            raise state.JobLostError(job.id)
        if chunk.get("kind") == tune.CHUNK_KIND:
            _autotune_chunk(db, settings, job, progress, chunk)
        else:
            _sweep_chunk(db, settings, job, progress, chunk)
        return
    if job.kind == JobKind.sweep:
        space = parse_sweep(spec)
        if chunks.should_split(settings, len(space)):
            _sweep_split(db, settings, job, progress, space)
            return
    else:
        _autotune(db, settings, job, progress, spec)
        return
    pre, truth = _preprocessed_inputs(db, settings, job, progress)
    res: Any = sweep(pre, None, parse_sweep(spec), truth=truth,
                     progress=progress.scaled(0.2, 0.98))
    _store_sweep(db, job, progress, res.to_dict(), _sweep_summary(res))


def _autotune(db: Database, settings: Settings, job: Job, progress: Progress,
              spec: dict[str, Any]) -> None:
    """An autotune run (fusion.tuning.autotune); its batches of evaluations split into chunk
    jobs where that pays (backend.jobs.tune). The chunk jobs are removed when it ends, unless
    it was lost (a new attempt may be using them)."""
    from fusion.pipeline import parse_config
    from fusion.tuning import autotune, check_autotune

    base = parse_config(spec.get("base") or {})
    bounds = spec.get("bounds")
    kw: dict[str, Any] = {
        "params": spec.get("params"), "method": spec.get("method", "Nelder-Mead"),
        "bounds": {k: (float(v[0]), float(v[1])) for k, v in bounds.items()} if bounds
        else None}
    max_evaluations = int(spec.get("max_evaluations", 120))
    full, _, _ = check_autotune(base, kw["params"], kw["bounds"], method=kw["method"])
    prep = _prepared_recording(db, settings, job, progress)
    work = progress.scaled(0.2, 0.98)
    evaluator = None
    if settings.AUTOTUNE_CHUNK_POINTS > 0:
        chunks.forget(db, settings, job.target_id)  # what an earlier attempt left
        evaluator = tune.ChunkedEvaluator(db, settings, job, progress.worker_id, work, prep,
                                          base, full, max_evaluations, run_claimed)
    try:
        res = autotune(prep, base, **kw, max_evaluations=max_evaluations, progress=work,
                       evaluate_batch=evaluator)
    except state.JobLostError:
        raise
    except BaseException:
        if evaluator is not None:
            chunks.cancel(db, chunks.all_chunk_targets(job.target_id))
            chunks.forget(db, settings, job.target_id)
        raise
    summary = _tune_summary(res)
    if evaluator is not None and (split := evaluator.summary()) is not None:
        summary["chunks"] = split
    _store_sweep(db, job, progress, res.to_dict(), summary)


def _store_sweep(db: Database, job: Job, progress: Progress, result: dict[str, Any],
                 summary: dict[str, Any]) -> None:
    """The job's last step: succeeded (if still this worker's) with the sweep's result."""
    progress("write", 0.99)
    with db.session() as s:
        if not state.finish(s, job.id, JobStatus.succeeded, worker_id=progress.worker_id):
            raise state.JobLostError(job.id)
        s.execute(update(Sweep).where(Sweep.id == job.target_id).values(
            result=result, summary=summary))


def _sweep_split(db: Database, settings: Settings, job: Job, progress: Progress,
                 space: Any) -> None:
    """A sweep as chunks on every worker (backend.jobs.chunks); this job coordinates, runs
    chunks too and stores the merged result."""
    t0 = time.perf_counter()
    targets = chunks.start(db, settings, job, chunks.plan(len(space), settings.SWEEP_CHUNK_RUNS))
    docs = chunks.run_all(db, settings, job, targets, progress.worker_id,
                          progress.scaled(0.02, 0.98), run_claimed)
    res, workers = chunks.merge(space, docs, time.perf_counter() - t0)
    summary = _sweep_summary(res)
    summary["chunks"] = {"n": len(targets), "workers": workers}
    _store_sweep(db, job, progress, res.to_dict(), summary)
    chunks.forget(db, settings, job.target_id)


# the prepared recording of the last chunk this process ran: the next chunk of the same sweep
# skips the preparation (fusion.tuning.PreparedRecording is reusable across sweeps)
_PREPARED: dict[str, tuple[Any, Any]] = {}


def _prepared_recording(db: Database, settings: Settings, job: Job, progress: Progress) -> Any:
    from fusion.tuning.evaluate import PreparedRecording

    try:
        path = get_store(settings).local_path(cache_key(job.recording_id))
        st = path.stat()
        ident: Any = (str(path), st.st_mtime_ns, st.st_size)
    except FileNotFoundError:
        ident = None
    hit = _PREPARED.get(job.recording_id)
    if hit is not None and ident is not None and hit[0] == ident:
        return hit[1]
    pre, truth = _preprocessed_inputs(db, settings, job, progress, share=0.1)
    prep = PreparedRecording(pre, truth)
    _PREPARED.clear()
    _PREPARED[job.recording_id] = (ident, prep)
    return prep


def _autotune_chunk(db: Database, settings: Settings, job: Job, progress: Progress,
                    chunk: dict[str, Any]) -> None:
    """One chunk of an autotune batch (backend.jobs.tune.run_chunk) on the prepared recording
    this process keeps."""
    with db.session() as s:
        if s.get(Sweep, chunk["sweep_id"]) is None:
            raise state.JobLostError(job.id)
    prep = _prepared_recording(db, settings, job, progress)
    tune.run_chunk(settings, job.target_id, chunk, prep, progress.worker_id,
                   progress.scaled(0.1, 0.98))
    with db.session() as s:
        if not state.finish(s, job.id, JobStatus.succeeded, worker_id=progress.worker_id):
            raise state.JobLostError(job.id)


def _sweep_chunk(db: Database, settings: Settings, job: Job, progress: Progress,
                 chunk: dict[str, Any]) -> None:
    """One chunk: the same fusion.tuning.sweep on configurations [lo, hi) of the sweep; its
    rows (indexes of the whole sweep) stored for the coordinator."""
    import json

    from fusion.tuning import parse_sweep, sweep
    from fusion.tuning.space import expand

    with db.session() as s:
        row = s.get(Sweep, chunk["sweep_id"])
        if row is None:
            raise state.JobLostError(job.id)
        spec = dict(row.spec)
    space = parse_sweep(spec)
    lo, hi = int(chunk["lo"]), int(chunk["hi"])
    part = expand(space.base, space.kind, space.params, list(space.points[lo:hi]), space.seed)
    prep = _prepared_recording(db, settings, job, progress)
    res = sweep(prep, None, part, progress=progress.scaled(0.1, 0.98))
    doc = {"rows": [{**r.to_dict(), "index": r.index + lo} for r in res.rows],
           "reference": res.reference, "prepare_s": res.prepare_s, "elapsed_s": res.elapsed_s,
           "worker_id": progress.worker_id}
    get_store(settings).put_bytes(keys.chunk(job.target_id, "rows.json"),
                                  json.dumps(doc).encode())
    with db.session() as s:
        if not state.finish(s, job.id, JobStatus.succeeded, worker_id=progress.worker_id):
            raise state.JobLostError(job.id)


TASKS: dict[JobKind, Callable[[Database, Settings, Job, Progress], None]] = {
    JobKind.process: _process, JobKind.solve: _solve, JobKind.sweep: _sweep,
    JobKind.autotune: _sweep}
assert set(TASKS) == set(JobKind), "every job kind has a task"


def run_claimed(db: Database, settings: Settings, job_id: str, worker_id: str) -> str:
    """Run a job this worker has claimed; always records a final state. Returns it."""
    from fusion.errors import FusionError

    with db.session() as s:
        job = s.get(Job, job_id)
    if job is None:
        return "lost"
    progress = Progress(db, job_id, worker_id, job.timeout_s or settings.JOB_TIMEOUT_S)
    hb = _Heartbeat(db, job_id, worker_id)
    hb.start()
    final: JobStatus
    error: dict[str, Any] | None
    try:
        TASKS[JobKind(job.kind)](db, settings, job, progress)
        return JobStatus.succeeded
    except state.JobLostError:
        return "lost"
    except JobCancelledError as exc:
        final, error = JobStatus.cancelled, {"code": "cancelled", "message": str(exc),
                                             "details": []}
    except JobTimeoutError as exc:
        final, error = JobStatus.failed, {"code": "timeout", "message": str(exc), "details": []}
    except FusionError as exc:
        final, error = JobStatus.failed, fusion_error_body(exc)
    except chunks.ChunkFailedError as exc:  # a chunk of the sweep failed for good
        final, error = JobStatus.failed, exc.error
    except Exception as exc:
        log.exception("job %s failed", job_id)
        tb = traceback.format_exception_only(type(exc), exc)[-1].strip()
        final, error = JobStatus.failed, {"code": "internal_error", "message": tb[:2000],
                                          "details": []}
    finally:
        hb.stop.set()
    with db.session() as s:
        if not state.finish(s, job_id, final, error, worker_id=worker_id):
            return "lost"
    _cleanup_outputs(settings, job)
    return final


def _work_dir(settings: Settings, job: Job) -> Path:
    """A temp folder of this host for a job's output files before they are stored (named
    tmp/job-<job id>-..., so that the folder of a killed job is found again)."""
    settings.tmp_dir.mkdir(parents=True, exist_ok=True)
    return settings.tmp_dir / f"job-{job.id}-out-{uuid.uuid4().hex}"


def _cleanup_outputs(settings: Settings, job: Job) -> None:
    if job.kind == JobKind.solve and job.solution_id:
        get_store(settings).delete_prefix(keys.result(job.solution_id))


def discard_partial_outputs(settings: Settings, job: Job) -> None:
    """What a job that died (killed worker, timeout) may have left half-written: its temp input
    folder and the hidden temp folders of results.write_tables. A finished output folder of a
    failed solve is removed too (it is never served: the solution is not succeeded)."""
    for d in settings.tmp_dir.glob(f"job-{job.id}-*"):
        shutil.rmtree(d, ignore_errors=True)
    target = job.solution_id if job.kind == JobKind.solve else job.recording_id
    base = settings.results_dir if job.kind == JobKind.solve else settings.processed_dir
    if target:
        for d in base.glob(f".{target}.*"):
            shutil.rmtree(d, ignore_errors=True)
    _cleanup_outputs(settings, job)


def execute(db: Database, settings: Settings, job_id: str, worker_id: str | None = None) -> str:
    """Claim a queued job and run it in this process; 'not_queued' when it could not be claimed."""
    worker_id = worker_id or f"inline:{os.getpid()}"
    if not state.claim(db, job_id, worker_id):
        return "not_queued"
    return run_claimed(db, settings, job_id, worker_id)
