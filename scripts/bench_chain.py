"""Benchmark of the whole chain on a 1-hour simulated recording (prints its figures).

    .venv/bin/python scripts/bench_chain.py [--minutes 60]

Times: simulate (not part of the chain), read, preprocess (sync, calibration, GPS), solve with
the paper's LKF (1 s and 4 s updates), and with RTS smoothing, and writing what `python -m
fusion process` writes (fused.csv, ins.csv and the JSON files); each the best of 3 after a
warm-up run. The whole chain (read + preprocess + 1 s solve + write) is printed against the
speed issue's target of 0.8 s for 60 minutes.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

from fusion.cli import write_process_outputs  # noqa: E402
from fusion.pipeline import load_recording, load_truth, parse_config, preprocess, solve  # noqa: E402
from fusion.simulate import SimParams, simulate_run  # noqa: E402


def timed(label: str, fn, repeat: int = 1):
    best = float("inf")
    out = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    print(f"{label:<44s} {best:8.3f} s")
    return out, best


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--minutes", type=float, default=60.0)
    ap.add_argument("--encoding", default="float32")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        run = Path(tmp) / "run"
        params = dataclasses.replace(SimParams(), seed=3, duration_s=args.minutes * 60.0,
                                     encoding=args.encoding)
        t0 = time.perf_counter()
        res = simulate_run(run, params)
        print(f"simulated {res.n_samples} samples ({args.minutes:.0f} min at "
              f"{params.sample_rate_hz:g} Hz, {args.encoding}) in {time.perf_counter() - t0:.2f} s")
        truth = load_truth(run / "truth.csv")
        cfg1 = parse_config({"update": {"every_s": 1}})
        cfg4s = parse_config({"update": {"every_s": 4}, "smoother": True})
        # warm-up (numba caches, imports)
        solve(preprocess(load_recording(run)), cfg1, truth=truth)
        rec, t_read = timed("read (run.json, DAQ, calibration, .pos)",
                            lambda: load_recording(run), 3)
        pre, t_pre = timed("preprocess (sync, calibration, GPS tracks)", lambda: preprocess(rec), 3)
        sol, t_s1 = timed("solve: paper LKF, 1 s CP updates", lambda: solve(pre, cfg1, truth), 3)
        sol4, t_s4 = timed("solve: paper LKF, 4 s CP updates + RTS",
                           lambda: solve(pre, cfg4s, truth), 3)
        out = Path(tmp) / "out"
        _, t_write = timed("write fused.csv, ins.csv and the JSON files",
                           lambda: write_process_outputs(out, pre, sol), 3)
        total = t_read + t_pre + t_s1 + t_write
        target = 0.8 * args.minutes / 60.0
        verdict = "ok" if total <= target else f"missed by {total / target:.1f}x"
        print(f"{'whole chain (read, preprocess, 1 s solve, write)':<44s} {total:8.3f} s"
              f"   target <= {target:.2f} s: {verdict}")
        print(f"horizontal RMS vs truth: 1 s {sol.metrics['horizontal_rms_m']:.3f} m, "
              f"4 s + RTS {sol4.metrics['horizontal_rms_m']:.3f} m")


if __name__ == "__main__":
    main()
