"""Tuning: sweeps of configurations over one recording, and innovation-likelihood autotuning.

    space = parse_sweep({"base": {...}, "grid": {"noise.q_position_m": [0.1, 1, 5],
                                                  "update.every_s": [1, 4]}})
    res = sweep(pre, None, space, truth=truth)           # one row per configuration
    res.best("horizontal_rms_m").config; res.to_dict()  # JSON-safe, for the service

    tune = autotune(pre, parse_config({}))           # DEFAULT_TUNE_PARAMS of the model
    tune.config, tune.values, tune.log_likelihood_after, tune.metrics_before/after

Only the filter and the metrics run per configuration: alignment, reference, INS-alone run and
the measurement arrays are prepared once (``fusion.tuning.evaluate.PreparedRecording``).

The tuning criterion (Mehra's maximum-likelihood adaptive filtering) is the Gaussian innovation
log-likelihood of the forward pass over the GPS updates, ``sum_k -0.5 (log det S_k +
nu_k^T S_k^-1 nu_k + d_k log 2 pi)`` with ``S_k = H P_k^- H^T + R_k`` (section V's update).
It needs no truth, so it works on field recordings. Limits: with ``use_reported_sd`` the
position R is ``max(r_position_m, reported sd)^2``, so r_position_m below the reported sd has
no effect; the augmented model's pseudo-measurements (NHC, ZUPT) are not in the sum, and its
log det S is the diagonal approximation (see ``innovation_log_likelihood``).
"""

from __future__ import annotations

import copy
import math
import multiprocessing
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from fusion.config import FilterConfig, parse_config
from fusion.errors import ConfigError, FusionError
from fusion.io.truth import Truth
from fusion.nav.lkf_batch import BLOCK
from fusion.preparation import FilterInputs
from fusion.results import Preprocessed
from fusion.tuning.batch import CHUNK_BYTES, batch_key, score_group
from fusion.tuning.evaluate import METRICS, PreparedRecording, innovation_log_likelihood
from fusion.tuning.space import (
    MAX_RUNS,
    SweepSpace,
    check_key,
    config_value,
    parse_sweep,
    set_dotted,
)

__all__ = [
    "DEFAULT_TUNE_PARAMS", "MAX_RUNS", "METRICS", "PreparedRecording", "SweepResult", "SweepRow",
    "EvaluateBatch", "SweepSpace", "TuneResult", "autotune", "innovation_log_likelihood",
    "log_likelihoods", "parse_sweep", "sweep",
]

Progress = Callable[[str, float], None]

#: how ``best`` ranks each metric: "min", "max", or a target value approached in |x - target|
#: (in log ratio for the NIS ratio, whose ideal is 1)
METRIC_GOAL: dict[str, str | float] = {
    "horizontal_rms_m": "min", "horizontal_p95_m": "min", "horizontal_max_m": "min",
    "heading_rms_deg": "min", "velocity_rms_m_s": "min", "outage_max_error_m": "min",
    "nis_mean_over_dof": 1.0, "nis_fraction_outside_95": 0.05, "within_2_sigma": 0.954,
    "log_likelihood": "max",
}

#: the parameters tuned when none are named, per model
DEFAULT_TUNE_PARAMS: dict[str, tuple[str, ...]] = {
    "paper_lkf": ("noise.q_position_m", "noise.q_velocity_m_s", "noise.q_heading_rad",
                  "noise.r_position_m"),
    "augmented": ("augmented.acc_noise_m_s2_sqrt_hz", "augmented.gyro_noise_rad_s_sqrt_hz",
                  "augmented.pos_noise_m_sqrt_hz", "noise.r_position_m"),
}
#: settings a model does not read (tuning them would be a flat search)
UNUSED_BY_MODEL = {"augmented": ("noise.q_position_m", "noise.q_velocity_m_s",
                                 "noise.q_heading_rad")}


def _json_safe(v: Any) -> Any:
    if isinstance(v, dict):
        return {str(k): _json_safe(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_json_safe(x) for x in v]
    if isinstance(v, np.bool_):
        return bool(v)
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, float | np.floating):
        return float(v) if math.isfinite(v) else None
    return v


# --------------------------------------------------------------------------- sweep


@dataclass(frozen=True)
class SweepRow:
    index: int
    values: dict[str, Any]  # the varied values (dotted keys)
    config: dict[str, Any]  # FilterConfig.to_dict()
    metrics: dict[str, Any] | None  # METRICS; None when the run failed
    elapsed_s: float
    error: str | None = None

    def to_dict(self) -> dict[str, Any]:
        return _json_safe({"index": self.index, "values": self.values, "config": self.config,
                           "metrics": self.metrics, "elapsed_s": self.elapsed_s,
                           "error": self.error})


def _rank(metric: str, value: float) -> float:
    goal = METRIC_GOAL.get(metric, "min")
    if goal == "min":
        return value
    if goal == "max":
        return -value
    if metric == "nis_mean_over_dof":
        return abs(math.log(value)) if value > 0 else math.inf
    return abs(value - float(goal))


@dataclass(frozen=True)
class SweepResult:
    params: tuple[str, ...]
    kind: str
    rows: tuple[SweepRow, ...]
    reference: str  # "truth" | "carrier_phase" | "none": what the errors are against
    elapsed_s: float
    prepare_s: float
    n_jobs: int
    base: dict[str, Any] = field(default_factory=dict)

    @property
    def configs_per_s(self) -> float:
        run_s = self.elapsed_s - self.prepare_s
        return len(self.rows) / run_s if run_s > 0 else math.inf

    def best(self, metric: str = "horizontal_rms_m") -> SweepRow:
        """The row best by ``metric`` (see METRIC_GOAL); failed rows and None values skipped."""
        if metric not in METRICS or metric == "n_updates":
            raise ConfigError("metric", f"unknown metric {metric!r} (allowed: "
                              f"{', '.join(m for m in METRICS if m != 'n_updates')})")
        scored = [(r, r.metrics[metric]) for r in self.rows
                  if r.metrics is not None and r.metrics.get(metric) is not None]
        if not scored:
            raise ValueError(f"no configuration of the sweep has a value of {metric}")
        return min(scored, key=lambda rv: (_rank(metric, float(rv[1])), rv[0].index))[0]

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe: the varied keys, the metric names, one row per configuration."""
        return _json_safe({
            "kind": self.kind, "params": list(self.params), "metrics": list(METRICS),
            "metric_goal": METRIC_GOAL, "reference": self.reference, "base": self.base,
            "n_runs": len(self.rows), "n_failed": sum(r.metrics is None for r in self.rows),
            "elapsed_s": self.elapsed_s, "prepare_s": self.prepare_s, "n_jobs": self.n_jobs,
            "configs_per_s": self.configs_per_s, "rows": [r.to_dict() for r in self.rows],
        })


def _run_row(prep: PreparedRecording, i: int, values: dict[str, Any],
             cfg: FilterConfig) -> SweepRow:
    t0 = time.perf_counter()
    try:
        metrics: dict[str, Any] | None = prep.score(cfg)
        err = None
    except (FusionError, ValueError, np.linalg.LinAlgError) as exc:  # e.g. S not PD
        metrics, err = None, f"{type(exc).__name__}: {exc}"
    return SweepRow(index=i, values=values, config=cfg.to_dict(), metrics=metrics,
                    elapsed_s=time.perf_counter() - t0, error=err)


def _chunk_configs(n_samples: int, per_sample: int) -> int:
    """Configurations per batched call: whole blocks whose per-sample outputs (``per_sample``
    float64 per configuration and sample) fit CHUNK_BYTES."""
    per_block = per_sample * n_samples * BLOCK * 8
    return BLOCK * max(1, CHUNK_BYTES // max(per_block, 1))


def _run_rows(prep: PreparedRecording, space: SweepSpace, indices: Sequence[int],
              done: Callable[[int], None] | None = None) -> list[SweepRow]:
    """The rows of ``indices``: configurations that share their inputs (``batch_key``) in
    batched filter calls scored together, the others (and a batch that fails) one by one.
    Each row is the same whichever way it ran and whichever other rows ran with it."""
    rows: dict[int, SweepRow] = {}
    singles: list[int] = []
    groups: dict[tuple[Any, ...], list[tuple[int, FilterConfig, FilterInputs]]] = {}
    for i in indices:
        cfg = space.configs[i]
        try:
            inp = prep.filter_inputs(cfg)
            key = batch_key(cfg, inp)
        except (FusionError, ValueError):
            key = None  # reported by its row
        if key is None:
            singles.append(i)
        else:
            groups.setdefault(key, []).append((i, cfg, inp))
    # scored in the kernel: the scored horizontal errors, and north and east for the
    # withheld epochs of a carrier-phase reference
    chunk = _chunk_configs(prep.t.size, 3 if prep.ref_kind == "carrier_phase" else 1)
    for members in groups.values():
        out = None
        for s in range(0, len(members), chunk):
            part = members[s:s + chunk]
            t0 = time.perf_counter()
            try:
                metrics, out = score_group(prep, [c for _, c, _ in part],
                                           [p for _, _, p in part], out)
            except (FusionError, ValueError, np.linalg.LinAlgError):
                singles.extend(i for i, _, _ in part)  # one by one names the failing one
                continue
            el = (time.perf_counter() - t0) / len(part)
            for (i, cfg, _), met in zip(part, metrics, strict=True):
                rows[i] = SweepRow(index=i, values=space.points[i], config=cfg.to_dict(),
                                   metrics=met, elapsed_s=el)
            if done is not None:
                done(len(part))
    for i in singles:
        rows[i] = _run_row(prep, i, space.points[i], space.configs[i])
        if done is not None:
            done(1)
    return [rows[i] for i in indices]


def _run_rows_one_by_one(prep: PreparedRecording, space: SweepSpace,
                         indices: Sequence[int]) -> list[SweepRow]:
    """Every row by its own filter run and scoring (the reference of the batched path)."""
    return [_run_row(prep, i, space.points[i], space.configs[i]) for i in indices]


# the prepared recording and space of a parallel sweep, inherited by forked workers
_WORKER: dict[str, Any] = {}


def _worker_rows(chunk: Sequence[int]) -> list[SweepRow]:
    prep, space = _WORKER["prep"], _WORKER["space"]
    return _run_rows(prep, space, chunk)


def sweep(pre: Preprocessed | PreparedRecording, base: FilterConfig | None,
          space: SweepSpace | dict[str, Any], truth: Truth | None = None,
          progress: Progress | None = None, n_jobs: int = 1, *, batched: bool = True
          ) -> SweepResult:
    """Run every configuration of ``space`` (a SweepSpace or a sweep document) on one recording.

    Configurations that share their filter inputs run in batched filter calls (paper LKF
    without the smoother: ``fusion.tuning.batch``); ``batched=False`` runs each on its own
    (the same rows; for benchmarks). Any subset of a sweep's configurations gives each row the
    value the whole sweep gives it, which is the value ``solve`` of its configuration gives.

    ``base`` given: the space's varied values are applied onto ``base.to_dict()`` (instead of
    the sweep document's own "base"); None: onto the document's base.

    ``pre`` may be a ``PreparedRecording`` (reused across sweeps; then ``truth`` is ignored).
    ``n_jobs > 1`` forks worker processes (POSIX; falls back to one process where forking is
    not possible, e.g. inside a daemonic worker). Failed runs (a filter error) are rows with
    ``metrics=None`` and the error text.
    """
    progress = progress or (lambda phase, fraction: None)
    t_start = time.perf_counter()
    if not isinstance(space, SweepSpace):
        space = parse_sweep(space)
    if base is not None:
        space = space.rebase(base)
    prep = pre if isinstance(pre, PreparedRecording) else PreparedRecording(pre, truth)
    prep = prep.windowed(_one_window(cfg.window_gps_sow for cfg in space.configs))
    progress("prepare", 0.0)
    for cfg in space.configs:  # the measurement arrays, once per schedule/observation key
        try:
            prep.measurements(cfg)
            prep.ins(cfg)
        except FusionError:
            pass  # reported by its row
    prepare_s = time.perf_counter() - t_start
    n = len(space)
    rows: list[SweepRow | None] = [None] * n
    jobs = max(1, min(int(n_jobs), n))
    done = 0
    if jobs > 1:
        try:
            ctx = multiprocessing.get_context("fork")
            _run_row(prep, 0, space.points[0], space.configs[0])  # compile numba before forking
            _WORKER.update(prep=prep, space=space)
            # whole blocks of the batched kernel per task (rows do not depend on the split)
            size = max(BLOCK, -(-n // (jobs * 4 * BLOCK)) * BLOCK)
            chunks = [list(range(s, min(s + size, n))) for s in range(0, n, size)]
            with ctx.Pool(jobs) as pool:
                for part in pool.imap_unordered(_worker_rows, [c for c in chunks if c]):
                    for r in part:
                        rows[r.index] = r
                    done += len(part)
                    progress("sweep", done / n)
        except (ValueError, AssertionError, OSError):  # no fork / daemonic process
            jobs, done = 1, 0
        finally:
            _WORKER.clear()
    if jobs == 1:
        count = [0]

        def step(k: int) -> None:
            count[0] += k
            progress("sweep", count[0] / n)

        for r in (_run_rows(prep, space, range(n), step) if batched
                  else _run_rows_one_by_one(prep, space, range(n))):
            rows[r.index] = r
    progress("done", 1.0)
    return SweepResult(params=space.params, kind=space.kind,
                       rows=tuple(r for r in rows if r is not None), reference=prep.ref_kind,
                       elapsed_s=time.perf_counter() - t_start, prepare_s=prepare_s,
                       n_jobs=jobs, base=copy.deepcopy(space.base))


def _one_window(windows: Iterable[tuple[float, float] | None]) -> tuple[float, float] | None:
    """The sweep's processing window: one for every configuration (set in the base)."""
    found = set(windows)
    if len(found) > 1:
        raise ConfigError("window_gps_sow", "a sweep runs on one processing window: set it in "
                          "the base configuration, not in the grid or the random space")
    return found.pop() if found else None


# --------------------------------------------------------------------------- autotune


@dataclass(frozen=True)
class TuneResult:
    config: FilterConfig  # the base with the values found
    params: tuple[str, ...]
    values_before: dict[str, float]
    values: dict[str, float]  # the values found
    bounds: dict[str, tuple[float, float]]
    log_likelihood_before: float
    log_likelihood_after: float
    likelihood: str  # "full" (log det of the full S) | "diagonal" (product of S's diagonal)
    trace: tuple[dict[str, Any], ...]  # every evaluation: values, log_likelihood
    metrics_before: dict[str, Any]
    metrics_after: dict[str, Any]
    n_evaluations: int
    elapsed_s: float
    method: str
    message: str
    at_bound: tuple[str, ...] = ()  # parameters that ended at (within 1 % of) a bound
    notes: tuple[str, ...] = ()
    n_batches: int = 0  # the batches the evaluations ran in (see ``autotune``)

    def to_dict(self) -> dict[str, Any]:
        return _json_safe({
            "config": self.config.to_dict(), "params": list(self.params),
            "values_before": self.values_before, "values": self.values,
            "bounds": {k: list(v) for k, v in self.bounds.items()},
            "log_likelihood_before": self.log_likelihood_before,
            "log_likelihood_after": self.log_likelihood_after, "likelihood": self.likelihood,
            "trace": list(self.trace), "metrics_before": self.metrics_before,
            "metrics_after": self.metrics_after, "n_evaluations": self.n_evaluations,
            "elapsed_s": self.elapsed_s, "method": self.method, "message": self.message,
            "at_bound": list(self.at_bound), "notes": list(self.notes),
            "n_batches": self.n_batches,
        })


def _with_values(base_doc: dict[str, Any], values: dict[str, float]) -> FilterConfig:
    d = copy.deepcopy(base_doc)
    for k, v in values.items():
        set_dotted(d, k, float(v))
    return parse_config(d)


def check_autotune(
    base: FilterConfig,
    params: Sequence[str] | None = None,
    bounds: dict[str, tuple[float, float]] | None = None,
    *,
    method: str = "Nelder-Mead",
    likelihood: str = "auto",
) -> tuple[bool, dict[str, float], dict[str, tuple[float, float]]]:
    """The checks of an autotune request that need no recording (the service runs them before
    it queues the job): (full likelihood?, start values of the tuned keys, their bounds), or
    ConfigError naming the key (``params.noise.q_foo``, ``bounds.noise.r_position_m``)."""
    if method not in ("Nelder-Mead", "L-BFGS-B"):
        raise ConfigError("method", f"must be 'Nelder-Mead' or 'L-BFGS-B', got {method!r}")
    if likelihood not in ("auto", "full", "diagonal"):
        raise ConfigError("likelihood", f"must be auto, full or diagonal, got {likelihood!r}")
    if likelihood == "full" and base.model != "paper_lkf":
        raise ConfigError("likelihood", "the full log det S needs model paper_lkf")
    full = base.model == "paper_lkf" if likelihood == "auto" else likelihood == "full"
    if params is None:
        params = DEFAULT_TUNE_PARAMS[base.model]
    if not params:
        raise ConfigError("params", "name at least one parameter to tune")
    if len(set(params)) != len(params):
        raise ConfigError("params", "names a parameter twice")
    for k in params:
        if k in UNUSED_BY_MODEL.get(base.model, ()):
            raise ConfigError(f"params.{k}", f"not used by the {base.model} model (its process "
                              "noise is in augmented.*)")
    base_doc = base.to_dict()
    x0: dict[str, float] = {}
    for k in params:
        check_key(k, "params")
        v = config_value(base_doc, k)
        if isinstance(v, bool) or not isinstance(v, int | float) or not v > 0:
            raise ConfigError(f"params.{k}", f"must name a positive numeric setting of the "
                              f"{base.model} configuration, its value is {v!r}")
        x0[k] = float(v)
    for k in bounds or {}:
        if k not in params:
            raise ConfigError(f"bounds.{k}", "bounds given for a parameter that is not tuned")
    bnd: dict[str, tuple[float, float]] = {}
    for k in params:
        lo, hi = (bounds or {}).get(k, (x0[k] / 1e5, x0[k] * 1e3))
        if k in (bounds or {}) and not 0 < float(lo) < float(hi):
            raise ConfigError(f"bounds.{k}", f"needs 0 < lo < hi, got [{lo:g}, {hi:g}]")
        lo, hi = max(float(lo), 1e-9), min(float(hi), 1e4)
        if not 0 < lo < hi:
            raise ConfigError(f"bounds.{k}", f"needs 0 < lo < hi, got [{lo:g}, {hi:g}]")
        bnd[k] = (lo, hi)
    return full, x0, bnd


#: evaluates the log-likelihood of a batch of points (tuned values, dotted keys), in order;
#: NaN where the filter failed. The service splits a batch over its workers.
EvaluateBatch = Callable[[Sequence[dict[str, float]]], list[float]]


def log_likelihoods(pre: PreparedRecording, base: FilterConfig,
                    points: Sequence[dict[str, float]], *, full: bool) -> list[float]:
    """The innovation log-likelihood of ``base`` with each point's values applied (NaN where
    the filter fails): what autotune maximises, evaluated one point after the other. Any
    subset of a batch gives each point the value the whole batch gives it."""
    prep = pre.windowed(base.window_gps_sow)
    base_doc = base.to_dict()
    out: list[float] = []
    for vals in points:
        try:
            ll, _ = prep.log_likelihood(_with_values(base_doc, vals), full=full)
        except (FusionError, ValueError, np.linalg.LinAlgError):
            ll = float("nan")
        out.append(float(ll) if math.isfinite(ll) else float("nan"))
    return out


def autotune(
    pre: Preprocessed | PreparedRecording,
    base: FilterConfig,
    params: Sequence[str] | None = None,
    truth: Truth | None = None,
    bounds: dict[str, tuple[float, float]] | None = None,
    *,
    method: str = "Nelder-Mead",
    max_evaluations: int = 120,
    likelihood: str = "auto",
    progress: Progress | None = None,
    evaluate_batch: EvaluateBatch | None = None,
) -> TuneResult:
    """Choose the noise values ``params`` by maximising the innovation log-likelihood.

    Optimises log10 of each value with scipy (``Nelder-Mead`` with bounds, or ``L-BFGS-B`` with
    forward-difference gradients); one filter run per evaluation. Default bounds: 1e-5 .. 1e3
    times the base value (within the configuration's (0, 1e4]). ``likelihood``: "full" (exact
    log det S, paper_lkf only), "diagonal", or "auto" (full for paper_lkf). ``truth`` only
    scores the metrics before/after; the criterion never sees it.

    Points are evaluated in batches where the method allows it: L-BFGS-B's every call (the
    point and one step per parameter, its forward-difference gradient: n + 1 points) and
    Nelder-Mead's initial simplex (n + 1 points); Nelder-Mead's later steps depend on each
    other's values and stay one point at a time (batches of one). ``evaluate_batch`` evaluates
    a batch (default: ``log_likelihoods`` here, in order); whoever evaluates it, the result
    (values, trace order, n_evaluations) is the same as long as it returns those values.
    ``max_evaluations`` bounds the evaluations (L-BFGS-B: calls of n + 1 points each).
    """
    from scipy.optimize import minimize

    t_start = time.perf_counter()
    progress = progress or (lambda phase, fraction: None)
    full, x0, bnd = check_autotune(base, params, bounds, method=method, likelihood=likelihood)
    params = tuple(x0)
    base_doc = base.to_dict()
    prep = pre if isinstance(pre, PreparedRecording) else PreparedRecording(pre, truth)
    prep = prep.windowed(base.window_gps_sow)
    evaluate: EvaluateBatch = evaluate_batch or (
        lambda points: log_likelihoods(prep, base, points, full=full))
    keys = tuple(params)
    lb = np.log10([bnd[k][0] for k in keys])
    ub = np.log10([bnd[k][1] for k in keys])
    trace: list[dict[str, Any]] = []
    seen: dict[tuple[float, ...], float] = {}  # every point evaluated (by its values)
    n_batches = [0]

    def values_of(theta: np.ndarray) -> dict[str, float]:
        return {k: float(10.0 ** np.clip(x, a, b)) for k, x, a, b in zip(keys, theta, lb, ub,
                                                                          strict=True)}

    def logliks(thetas: Sequence[np.ndarray]) -> list[float]:
        """The log-likelihoods of ``thetas``: the points not evaluated yet as one batch."""
        pts = [values_of(th) for th in thetas]
        new: list[dict[str, float]] = []
        for vals in pts:
            ident = tuple(vals.values())
            if ident not in seen and vals not in new:
                new.append(vals)
        if new:
            got = evaluate(new)
            if len(got) != len(new):
                raise FusionError(f"the batch evaluator returned {len(got)} values for "
                                  f"{len(new)} points")
            n_batches[0] += 1
            for vals, ll in zip(new, got, strict=True):
                ll = float(ll)
                seen[tuple(vals.values())] = ll
                trace.append({"values": vals, "log_likelihood": ll if math.isfinite(ll)
                              else None})
            progress("autotune", min(1.0, len(trace) / max_evaluations))
        return [seen[tuple(v.values())] for v in pts]

    def cost(ll: float) -> float:
        return -ll if math.isfinite(ll) else 1e300

    def objective(theta: np.ndarray) -> float:
        return cost(logliks([theta])[0])

    eps = 1e-4  # the forward-difference step in log10 of each value

    def gradient_points(theta: np.ndarray) -> tuple[list[np.ndarray], np.ndarray]:
        """The point and one forward step per parameter (backward where the step would leave
        the bounds): one batch."""
        steps = np.where(theta + eps <= ub, eps, -eps)
        pts = [theta]
        for i in range(len(keys)):
            p = theta.copy()
            p[i] += steps[i]
            pts.append(p)
        return pts, steps

    def objective_and_gradient(theta: np.ndarray) -> tuple[float, np.ndarray]:
        pts, steps = gradient_points(theta)
        f = [cost(ll) for ll in logliks(pts)]
        grad = np.array([(f[i + 1] - f[0]) / steps[i] for i in range(len(keys))])
        return f[0], grad

    theta0 = np.clip(np.log10([x0[k] for k in keys]), lb, ub)
    if method == "Nelder-Mead":
        # a simplex of one decade per parameter (toward the inside of the bounds), evaluated
        # as one batch; scipy's own evaluations of it are then looked up
        simplex = [theta0]
        for i in range(len(keys)):
            p = theta0.copy()
            p[i] = p[i] - 1.0 if p[i] - 1.0 >= lb[i] else p[i] + 1.0
            simplex.append(np.clip(p, lb, ub))
        ll0 = logliks(simplex)[0]
    else:  # L-BFGS-B's first call, looked up when scipy makes it
        ll0 = logliks(gradient_points(theta0)[0])[0]
    if not math.isfinite(ll0):
        raise FusionError("the base configuration gives no innovation likelihood (no GPS "
                          "update applied, or the filter failed)")
    if method == "Nelder-Mead":
        opt = minimize(objective, theta0, method="Nelder-Mead", bounds=list(zip(lb, ub,
                                                                               strict=True)),
                       options={"maxfev": max_evaluations, "initial_simplex": np.array(simplex),
                                "xatol": 1e-3, "fatol": 1e-3})
    else:
        opt = minimize(objective_and_gradient, theta0, method="L-BFGS-B", jac=True,
                       bounds=list(zip(lb, ub, strict=True)),
                       options={"maxfun": max(1, max_evaluations // (len(keys) + 1))})
    # the best evaluation seen (the optimiser's x may be a later, equal-or-worse point)
    finite = [tr for tr in trace if tr["log_likelihood"] is not None]
    best_tr = max(finite, key=lambda tr: tr["log_likelihood"])
    values = dict(best_tr["values"])
    cfg_after = _with_values(base_doc, values)
    at_bound = tuple(k for k in keys if values[k] <= bnd[k][0] * 1.01
                     or values[k] >= bnd[k][1] / 1.01)
    notes = []
    if cfg_after.use_reported_sd and "noise.r_position_m" in keys \
            and "position" in cfg_after.observations:
        sd = prep.measurements(cfg_after).sd_pos
        sd_min = float(np.nanmin(sd)) if sd is not None and np.any(np.isfinite(sd)) else None
        if sd_min is not None and values["noise.r_position_m"] < sd_min:
            notes.append(f"r_position_m {values['noise.r_position_m']:.3g} m is below every "
                         f"reported sd (>= {sd_min:.3g} m): with use_reported_sd the reported "
                         "sd is the position R, any value below it gives the same filter")
    progress("metrics", 1.0)
    return TuneResult(
        config=cfg_after, params=keys, values_before=x0, values=values, bounds=bnd,
        log_likelihood_before=ll0, log_likelihood_after=float(best_tr["log_likelihood"]),
        likelihood="full" if full else "diagonal", trace=tuple(trace),
        metrics_before=prep.score(base), metrics_after=prep.score(cfg_after),
        n_evaluations=len(trace), elapsed_s=time.perf_counter() - t_start, method=method,
        message=str(opt.message), at_bound=at_bound, notes=tuple(notes), n_batches=n_batches[0])
