"""Compile (or load from numba's cache) every numba kernel before the first solution needs it.

``warmup()`` calls each kernel the pipeline calls from Python once, through the same public
functions and with the same argument types a real run passes (float64 C-contiguous arrays,
int64 indices, Python ints, floats and bools): the filters and smoothers on a few samples of
synthetic input, the preprocessing (time sync, ...) on a 170 s simulated recording. With
``cache=True`` on every kernel the first call in a process either loads the machine code from
the cache (``NUMBA_CACHE_DIR``, else ``__pycache__`` beside the source) or compiles it and
writes it there; later processes then load it. A different argument type (a float32 or
non-contiguous array, an int where a float is expected) would make numba compile again, which
``tests/fusion/test_warmup.py`` checks by solving a simulated recording in a fresh process
after the warm-up and counting the kernels that compiled (none).

Run by ``python -m fusion warmup``, the Makefile's install step, the Docker image build and
at the start of every job worker (``backend/jobs``).
"""

from __future__ import annotations

import logging
import sys
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["KernelStats", "kernel_stats", "warmup"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class KernelStats:
    """One numba dispatcher: how many signatures it holds and how they got there."""

    name: str  # module.function
    signatures: int
    cache_hits: int  # signatures loaded from the cache
    cache_misses: int  # signatures compiled in this process (not found in the cache)


def kernel_stats() -> list[KernelStats]:
    """Every numba dispatcher defined in an imported ``fusion`` module (those called only from
    other kernels have no signature of their own: they are compiled into their callers)."""
    from numba.core.registry import CPUDispatcher

    out = []
    for mod_name, mod in sorted(sys.modules.items()):
        if mod is None or not (mod_name == "fusion" or mod_name.startswith("fusion.")):
            continue
        for attr, obj in sorted(vars(mod).items()):
            if isinstance(obj, CPUDispatcher) and obj.__module__ == mod_name:
                out.append(KernelStats(f"{mod_name}.{attr}", len(obj.signatures),
                                       sum(obj.stats.cache_hits.values()),
                                       sum(obj.stats.cache_misses.values())))
    return out


def _drive(n: int) -> tuple[Any, ...]:
    """A few samples of a turning drive: IMU inputs and position fixes every 5th sample."""
    t = np.arange(n) * 0.04
    f_b = np.column_stack([0.2 * np.sin(t), 0.5 * np.cos(t)])
    omega = 0.1 * np.sin(0.5 * t)
    dt = np.full(n, 0.04)
    nav0 = np.array([0.0, 0.0, 5.0, 0.0, 0.1])
    idx = np.arange(2, n, 5, dtype=np.int64)
    m = idx.size
    z = np.full((m, 5), np.nan)
    z[:, 0] = 5.0 * t[idx]
    z[:, 1] = 0.0
    z[:, 4] = 0.1
    R = np.full((m, 5), 1e-4)
    shift = np.zeros(m)
    return nav0, f_b, omega, dt, idx, shift, z, R


def _nav_kernels() -> None:
    from fusion.nav.kalman import PAPER_P0_DIAG, PAPER_QC_DIAG, run_lkf
    from fusion.nav.models import AugmentedSettings, run_augmented
    from fusion.nav.smoother import rts_smooth
    from fusion.nav.strapdown import integrate

    nav0, f_b, omega, dt, idx, shift, z, R = _drive(60)
    integrate(nav0, f_b, omega, dt, start=1)
    res = run_lkf(nav0, 1, f_b, omega, dt, PAPER_P0_DIAG, PAPER_QC_DIAG, idx, shift, z, R,
                  closed_loop=True, store_smoother=True)
    rts_smooth(res)
    run_augmented(nav0, 1, f_b, omega, dt, PAPER_P0_DIAG, idx, shift, z, R,
                  AugmentedSettings(), smoother=True)


def _attitude_kernel() -> None:
    from fusion.sensors.attitude import estimate_roll_pitch

    n = 20
    t = np.asarray(np.arange(n) * 0.01, dtype=np.float64)
    f = np.tile([0.0, 0.0, -9.8], (n, 1))
    w = np.zeros((n, 3))
    estimate_roll_pitch(f, w, t, 1, np.array([0.0, 0.0, -9.8]), np.zeros(n), np.full(n, 2.0))


def _preprocessing_kernels() -> None:
    # the time sync's kernels (and any other of the preprocessing) through the real
    # preprocessing of a short simulated recording: their internal arguments change with them
    import tempfile
    from pathlib import Path

    from fusion.pipeline import load_recording, preprocess
    from fusion.simulate import SimParams, simulate_run

    with tempfile.TemporaryDirectory(prefix="fusion-warmup-") as tmp:
        run = Path(tmp) / "run"
        simulate_run(run, SimParams(duration_s=170.0, rest0_s=120.0, rest1_s=5.0, stops=0,
                                    encoding="float32"))
        pre = preprocess(load_recording(run))
        # the batched sweep kernels (fusion.tuning.batch) with and without truth, on the
        # argument types a real sweep passes
        from fusion.pipeline import load_truth
        from fusion.tuning import parse_sweep, sweep

        # (3 configurations: the batched kernel scoring in it; 2: run_lkf each, _score_core)
        for n_cfg in (3, 2):
            space = parse_sweep({"random": {"noise.q_position_m": {"log_uniform": [0.1, 5]}},
                                 "n": n_cfg, "seed": 1})
            for truth in (load_truth(run / "truth.csv"), None):
                sweep(pre, None, space, truth=truth)


_STEPS = (("navigation filters and smoothers", _nav_kernels),
          ("attitude", _attitude_kernel), ("preprocessing", _preprocessing_kernels))


def warmup(failures: list[str] | None = None) -> list[KernelStats]:
    """Compile or load every kernel the pipeline calls; returns the kernels' statistics.

    Never raises (a worker starts even when a warm-up step fails: its kernels then compile
    at their first use); a failed step is logged and appended to ``failures``."""
    for label, step in _STEPS:
        try:
            step()
        except Exception as exc:  # noqa: BLE001 - reported, never fatal
            log.warning("warm-up of the %s kernels failed: %s", label, exc, exc_info=True)
            if failures is not None:
                failures.append(f"{label}: {type(exc).__name__}: {exc}")
    return [k for k in kernel_stats() if k.signatures]


def main() -> int:
    """``python -m fusion warmup``: one line per kernel, then the total; 1 if a step failed."""
    t0 = time.perf_counter()
    failures: list[str] = []
    stats = warmup(failures)
    elapsed = time.perf_counter() - t0
    for k in stats:
        print(f"{k.name}: {k.cache_misses} compiled, {k.cache_hits} loaded from the cache")
    compiled = sum(k.cache_misses for k in stats)
    print(f"{len(stats)} kernels ready in {elapsed:.1f} s ({compiled} compiled)")
    for f in failures:
        print(f"warm-up step failed: {f}", file=sys.stderr)
    return 1 if failures else 0
