"""Benchmark the numba LKF against the filterpy oracle, and the RTS smoother.

Usage: .venv/bin/python scripts/bench_kalman.py [--steps 90000] [--repeat 5]

1 h at 25 Hz = 90,000 steps with 1 s fixes (position, velocity, heading). Both filters run the
same inputs over the same steps, the same way: both warmed up first (numba compiled or loaded
from its cache, filterpy and scipy imported: no import or compilation is timed), then
``--repeat`` interleaved rounds (``--calls`` numba calls, one filterpy call, ...), and the median of
each side is quoted (with the ratio of the medians and the min..max of the per-round ratios, which
hold when the machine's speed drifts). Agreement: the max abs difference of their outputs.
"""

from __future__ import annotations

import os

os.environ["OPENBLAS_NUM_THREADS"] = "1"
os.environ.setdefault("MKL_NUM_THREADS", "1")

import argparse  # noqa: E402
import statistics  # noqa: E402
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


def _timed(fn, cpu: list[float] | None = None) -> tuple[float, object]:
    """Wall time of ``fn()`` (and its process CPU time appended to ``cpu``)."""
    c0 = time.process_time()
    t0 = time.perf_counter()
    out = fn()
    t = time.perf_counter() - t0
    if cpu is not None:
        cpu.append(time.process_time() - c0)
    return t, out


def _span(args: tuple, n: int) -> tuple:
    nav0, start, f_b, w, dt, P0, qc, idx, shift, z, R = args
    keep = idx < n
    return (nav0, start, f_b[:n], w[:n], dt[:n], P0, qc, idx[keep], shift[keep], z[keep],
            R[keep])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--steps", type=int, default=90_000)
    ap.add_argument("--repeat", type=int, default=5, help="interleaved rounds (default 5)")
    ap.add_argument("--calls", type=int, default=9,
                    help="numba calls per round (default 9; filterpy: one per round)")
    a = ap.parse_args()
    n = a.steps
    args = make_inputs(n)
    print(f"inputs: {n} steps ({n / RATE_HZ / 3600:.2f} h at {RATE_HZ:g} Hz), "
          f"{args[7].size} fix epochs (1 s)")

    # warm-up, not timed: numba compiled or loaded from its cache, filterpy and scipy imported
    small = _span(args, 500)
    rts_smooth(run_lkf(*small, store_smoother=True))
    run_lkf_filterpy(*small)

    t_nb, t_or, t_st, t_rts, t_re = [], [], [], [], []
    c_nb: list[float] = []
    c_or: list[float] = []
    c_re: list[float] = []
    nb = ref = res_st = None
    buf = run_lkf(*args)
    for _ in range(max(1, a.repeat)):
        for _ in range(a.calls):  # each call is a few ms: several per round, all in the medians
            t, nb = _timed(lambda: run_lkf(*args), c_nb)
            t_nb.append(t)
            t, _ = _timed(lambda: run_lkf(*args, out=buf), c_re)
            t_re.append(t)
        t, ref = _timed(lambda: run_lkf_filterpy(*args), c_or)
        t_or.append(t)
        t, res_st = _timed(lambda: run_lkf(*args, store_smoother=True))
        t_st.append(t)
        t, _ = _timed(lambda r=res_st: rts_smooth(r))
        t_rts.append(t)
    assert nb is not None and ref is not None
    diff = max(float(np.nanmax(np.abs(getattr(nb, k) - getattr(ref, k))))
               for k in ("nav", "ref", "P_diag", "innov", "S_diag"))
    # relative: each column's difference over its largest magnitude
    rel = 0.0
    for k in ("nav", "ref", "P_diag", "innov", "S_diag", "nis"):
        x, y = np.nan_to_num(getattr(nb, k)), np.nan_to_num(getattr(ref, k))
        scale = np.max(np.abs(y), axis=0)
        rel = max(rel, float(np.max(np.abs(x - y) / np.where(scale > 0, scale, 1.0))))

    med = statistics.median
    steps = n - 1
    per_round = [med(t_nb[i * a.calls:(i + 1) * a.calls]) for i in range(len(t_or))]
    ratios = [o / b for o, b in zip(t_or, per_round, strict=True)]
    ns = med(c_nb) / steps * 1e9
    ratio_cpu = med(c_or) / med(c_nb)
    print(f"rounds: {len(t_or)} interleaved, each {a.calls} numba calls and one filterpy call "
          f"(median; min..max)")
    print(f"filterpy loop:   {med(t_or):.2f} s over {steps} steps, "
          f"{med(t_or) / steps * 1e9:,.0f} ns/step ({min(t_or):.2f}..{max(t_or):.2f} s)")
    print(f"numba run_lkf:   {med(t_nb) * 1e3:.1f} ms over {steps} steps, "
          f"{med(t_nb) / steps * 1e9:,.0f} ns/step ({min(t_nb) * 1e3:.1f}..{max(t_nb) * 1e3:.1f} "
          f"ms); with store_smoother {med(t_st) * 1e3:.1f} ms")
    print(f"ratio (wall):    {med(t_or) / med(t_nb):.0f}x (per round {min(ratios):.0f}.."
          f"{max(ratios):.0f}x)")
    print(f"CPU time:        filterpy {med(c_or) / steps * 1e9:,.0f} ns/step, numba "
          f"{ns:,.1f} ns/step (the whole run_lkf call; {med(c_re) / steps * 1e9:,.1f} ns/step "
          f"with preallocated outputs), this process's CPU only: steadier than wall time on a "
          f"shared machine")
    print(f"LKF ns/step:     {ns:.1f} (target <= 60: {'met' if ns <= 60 else 'MISSED'})")
    print(f"ratio (CPU):     {ratio_cpu:.0f}x filterpy (target >= 600x: "
          f"{'met' if ratio_cpu >= 600 else 'MISSED'})")
    print(f"agreement:       relative {rel:.1e} (each column's max abs difference over its "
          f"largest magnitude; nav, ref, P_diag, innov, S_diag, NIS); max abs diff {diff:.2e}")
    print(f"RTS smoother:    {med(t_rts) * 1e3:.1f} ms over {n} steps")


if __name__ == "__main__":
    main()
