"""Benchmark the numba LKF against the filterpy oracle, and the RTS smoother.

Usage: .venv/bin/python scripts/bench_kalman.py [--steps 90000] [--oracle-steps 18000]

1 h at 25 Hz = 90,000 steps with 1 s fixes (position, velocity, heading). The oracle runs on the
first ``--oracle-steps`` samples (all of them with ``--oracle-steps 0``) and its time is scaled to
the full length; the max abs difference is over that span.
"""

from __future__ import annotations

import os

os.environ["OPENBLAS_NUM_THREADS"] = "1"
os.environ.setdefault("MKL_NUM_THREADS", "1")

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from fusion.nav.kalman import PAPER_P0_DIAG, run_lkf, run_lkf_filterpy  # noqa: E402
from fusion.nav.smoother import rts_smooth  # noqa: E402
from fusion.nav.strapdown import integrate  # noqa: E402

RATE_HZ = 25.0


def make_inputs(n: int, seed: int = 0) -> tuple:
    """A wandering 1-h drive: smooth speed and yaw-rate profiles, noisy IMU, 1 s fixes."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / RATE_HZ
    dt = np.full(n, 1.0 / RATE_HZ)
    v = 5.0 + 2.0 * np.sin(2 * np.pi * t / 97.0)
    dv = 2.0 * 2 * np.pi / 97.0 * np.cos(2 * np.pi * t / 97.0)
    w = 0.25 * np.sin(2 * np.pi * t / 41.0) * np.sin(2 * np.pi * t / 313.0)
    f_b = np.column_stack([dv, v * w])
    nav0 = np.array([0.0, 0.0, v[0], 0.0, 0.0])
    truth = integrate(nav0, f_b, w, dt)
    f_meas = f_b + np.array([0.02, -0.01]) + 0.05 * rng.standard_normal((n, 2))
    w_meas = w + 0.001 + 0.002 * rng.standard_normal(n)
    idx = np.arange(25, n, 25, dtype=np.int64)
    m = idx.size
    shift = np.full(m, 0.013)
    sd = np.array([0.02, 0.02, 0.03, 0.03, 0.01])
    z = truth[idx] + sd * rng.standard_normal((m, 5))  # (the shift is ignored in the truth)
    z[::3, 4] = np.nan
    R = np.tile(sd**2, (m, 1))
    qc = np.array([1e-6, 1e-6, 1e-4, 1e-4, 1e-6])
    return nav0, 0, f_meas, w_meas, dt, PAPER_P0_DIAG, qc, idx, shift, z, R


def _best_of(fn, repeat: int) -> tuple[float, object]:
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def _span(args: tuple, n: int) -> tuple:
    nav0, start, f_b, w, dt, P0, qc, idx, shift, z, R = args
    keep = idx < n
    return (nav0, start, f_b[:n], w[:n], dt[:n], P0, qc, idx[keep], shift[keep], z[keep],
            R[keep])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--steps", type=int, default=90_000)
    ap.add_argument("--oracle-steps", type=int, default=18_000)
    a = ap.parse_args()
    n = a.steps
    n_or = n if a.oracle_steps <= 0 else min(a.oracle_steps, n)
    args = make_inputs(n)
    print(f"inputs: {n} steps ({n / RATE_HZ / 3600:.2f} h at {RATE_HZ:g} Hz), "
          f"{args[7].size} fix epochs (1 s)")

    # warm up numba (compile or load the cache) before timing
    small = _span(args, 500)
    rts_smooth(run_lkf(*small, store_smoother=True))

    t_nb, _ = _best_of(lambda: run_lkf(*args), 5)
    t_nb_st, res_st = _best_of(lambda: run_lkf(*args, store_smoother=True), 3)
    t_rts, _ = _best_of(lambda: rts_smooth(res_st), 5)

    part = _span(args, n_or)
    t0 = time.perf_counter()
    ref = run_lkf_filterpy(*part)
    t_or = time.perf_counter() - t0
    t_or_full = t_or * (n - 1) / max(n_or - 1, 1)
    nb = run_lkf(*part)
    diff = max(float(np.nanmax(np.abs(getattr(nb, k) - getattr(ref, k))))
               for k in ("nav", "ref", "P_diag", "innov", "S_diag"))
    nis_rel = float(np.nanmax(np.abs(nb.nis - ref.nis) / np.maximum(1.0, np.abs(ref.nis))))

    if n_or < n:
        print(f"filterpy oracle: {t_or:.2f} s over the first {n_or} steps, scaled to {n} steps: "
              f"{t_or_full:.1f} s")
    else:
        print(f"filterpy oracle: {t_or:.2f} s over {n} steps")
    print(f"numba run_lkf:   {t_nb * 1e3:.1f} ms over {n} steps "
          f"({t_nb / n * 1e9:.0f} ns/step); with store_smoother: {t_nb_st * 1e3:.1f} ms")
    print(f"speed-up:        {t_or_full / t_nb:.0f}x (target >= 300x)")
    print(f"max abs diff:    {diff:.2e} (nav, ref, P_diag, innov, S_diag; target <= 1e-9); "
          f"NIS rel {nis_rel:.1e}")
    print(f"RTS smoother:    {t_rts * 1e3:.1f} ms over {n} steps")


if __name__ == "__main__":
    main()
