"""Benchmark sweeps and autotuning (fusion.tuning): configurations per second.

Usage: .venv/bin/python scripts/bench_sweep.py [--sample DIR] [--sim-minutes 20] [--n 100]
                                                [--jobs 2] [--no-autotune] [--batch-minutes 60]
                                                [--batch-n 64]

First the batched sweep against the one-by-one path on a simulated ``--batch-minutes`` recording:
``--batch-n`` paper-LKF configurations (random Q, R and P0) in one process, both paths warm,
interleaved rounds, medians of the process CPU time, printed as ns per configuration-step
(configurations x IMU samples) with the ratio and the largest relative difference of their rows.
Then a seeded random sweep of ``--n`` noise configurations (paper LKF; then the augmented
model on a quarter of that) on the shared sample (when present) and on a simulated recording
(fusion.simulate, written to a temporary folder), with one and ``--jobs`` processes, and the
likelihood autotune of the paper's Q. Prints figures; asserts nothing.
"""

from __future__ import annotations

import os

os.environ["OPENBLAS_NUM_THREADS"] = "1"
os.environ.setdefault("MKL_NUM_THREADS", "1")

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from fusion.pipeline import (  # noqa: E402
    load_recording,
    load_truth,
    parse_config,
    preprocess,
    solve,
)
from fusion.simulate import SimParams, simulate_run  # noqa: E402
from fusion.tuning import PreparedRecording, autotune, parse_sweep, sweep  # noqa: E402

FIELD_DATA = Path(os.environ.get(
    "FIELD_DATA_DIR", Path(__file__).resolve().parents[1].parent / "shared" / "field-data"))
SAMPLE = FIELD_DATA / "samples" / "theresienwiese-1998"

AUG_SPACE = {
    "augmented.acc_noise_m_s2_sqrt_hz": {"log_uniform": [5e-4, 5e-2]},
    "augmented.gyro_noise_rad_s_sqrt_hz": {"log_uniform": [3e-5, 3e-3]},
    "augmented.nhc_sigma_m_s": {"log_uniform": [0.01, 0.5]},
    "noise.r_position_m": {"log_uniform": [0.005, 0.5]},
}
SPACE = {
    "noise.q_position_m": {"log_uniform": [0.001, 10]},
    "noise.q_velocity_m_s": {"log_uniform": [0.001, 5]},
    "noise.q_heading_rad": {"log_uniform": [1e-5, 0.05]},
    "noise.r_position_m": {"log_uniform": [0.005, 0.5]},
}


def bench(name: str, run_dir: Path, n: int, jobs: int, do_tune: bool) -> None:
    t0 = time.perf_counter()
    pre = preprocess(load_recording(run_dir))
    truth = load_truth(run_dir / "truth.csv")
    t_pre = time.perf_counter() - t0
    dur_min = pre.report["recording"]["duration_s"] / 60.0
    print(f"\n== {name}: {pre.t_gps_s.size} IMU samples ({dur_min:.1f} min), "
          f"preprocess {t_pre:.2f} s")
    cfg0 = parse_config({})
    solve(pre, cfg0, truth=truth)  # compile numba
    t0 = time.perf_counter()
    reps = 10
    for _ in range(reps):
        solve(pre, cfg0, truth=truth)
    t_solve = (time.perf_counter() - t0) / reps
    print(f"solve() per configuration: {1e3 * t_solve:.1f} ms ({1 / t_solve:.0f} /s)")
    t0 = time.perf_counter()
    prep = PreparedRecording(pre, truth)
    print(f"PreparedRecording: {1e3 * (time.perf_counter() - t0):.1f} ms")
    for model, m, sp in (("paper_lkf", n, SPACE), ("augmented", max(4, n // 4), AUG_SPACE)):
        space = parse_sweep({"base": {"model": model}, "random": sp, "n": m, "seed": 1})
        sweep(prep, None, parse_sweep({"base": {"model": model}, "random": sp, "n": 1}))
        for j in sorted({1, jobs}):
            res = sweep(prep, None, space, n_jobs=j)
            fails = sum(r.metrics is None for r in res.rows)
            print(f"sweep {model:9s} n={m:4d} jobs={res.n_jobs}: {res.elapsed_s:.2f} s, "
                  f"{res.configs_per_s:.0f} configurations/s (prepare {1e3 * res.prepare_s:.0f}"
                  f" ms, {fails} failed)")
        b = res.best("horizontal_rms_m")
        ll = res.best("log_likelihood")
        fmt = ", ".join(f"{k.split('.')[1]}={v:.3g}" for k, v in b.values.items())
        rms = [r.metrics["horizontal_rms_m"] for r in res.rows if r.metrics]
        print(f"  RMS over the sweep {min(rms):.4f} .. {max(rms):.4f} m")
        print(f"  best RMS {b.metrics['horizontal_rms_m']:.4f} m at {fmt}")
        fmt = ", ".join(f"{k.split('.')[1]}={v:.3g}" for k, v in ll.values.items())
        print(f"  best log-likelihood {ll.metrics['log_likelihood']:.1f} "
              f"(RMS {ll.metrics['horizontal_rms_m']:.4f} m) at {fmt}")
    if not do_tune:
        return
    for base, params in ((cfg0, ("noise.q_position_m", "noise.q_velocity_m_s",
                                 "noise.q_heading_rad")),
                         (cfg0, None), (parse_config({"model": "augmented"}), None)):
        tu = autotune(prep, base, params=params, max_evaluations=120 if params else 150)
        params = tu.params
        print(f"[{base.model}]", *tu.notes)
        print(f"autotune {len(params)} params ({tu.method}, {tu.likelihood} log det S): "
              f"{tu.n_evaluations} runs in {tu.elapsed_s:.2f} s; log-likelihood "
              f"{tu.log_likelihood_before:.1f} -> {tu.log_likelihood_after:.1f}"
              + (f"; at bound: {', '.join(tu.at_bound)}" if tu.at_bound else ""))
        print("  values: " + ", ".join(f"{k.split('.')[1]} {tu.values_before[k]:.3g} -> "
                                       f"{v:.3g}" for k, v in tu.values.items()))
        for lab, mm in (("base", tu.metrics_before), ("tuned", tu.metrics_after)):
            print(f"  {lab}: RMS {mm['horizontal_rms_m']:.4f} m, p95 "
                  f"{mm['horizontal_p95_m']:.4f} m, heading {mm['heading_rms_deg']:.3f} deg, "
                  f"NIS/dof {mm['nis_mean_over_dof']:.3g}, within 2 sigma "
                  f"{mm['within_2_sigma']:.3f}")


BATCH_SPACE = {
    "noise.q_position_m": {"log_uniform": [0.001, 10]},
    "noise.q_velocity_m_s": {"log_uniform": [0.001, 5]},
    "noise.q_heading_rad": {"log_uniform": [1e-5, 0.05]},
    "noise.r_position_m": {"log_uniform": [0.005, 0.5]},
    "noise.p0_heading_rad": {"log_uniform": [0.001, 0.1]},
}


def bench_batched(run_dir: Path, n_cfg: int, rounds: int = 3) -> None:
    pre = preprocess(load_recording(run_dir))
    prep = PreparedRecording(pre, load_truth(run_dir / "truth.csv"))
    n = pre.t_gps_s.size
    space = parse_sweep({"base": {"model": "paper_lkf"}, "random": BATCH_SPACE, "n": n_cfg,
                         "seed": 5})
    a = sweep(prep, None, space)  # warm: kernels loaded, measurements and chi2 bounds cached
    b = sweep(prep, None, space, batched=False)
    rel = 0.0
    for ra, rb in zip(a.rows, b.rows, strict=True):
        for k, v in (rb.metrics or {}).items():
            w = (ra.metrics or {}).get(k)
            if v is not None and w is not None and v != 0:
                rel = max(rel, abs(w - v) / abs(v))
    t_b: list[float] = []
    t_o: list[float] = []
    for _ in range(rounds):
        for fn, acc in ((lambda: sweep(prep, None, space), t_b),
                        (lambda: sweep(prep, None, space, batched=False), t_o)):
            c0 = time.process_time()
            fn()
            acc.append(time.process_time() - c0)
    steps = n_cfg * n
    nb = statistics.median(t_b) / steps * 1e9
    no = statistics.median(t_o) / steps * 1e9
    print(f"\n== batched sweep: {n_cfg} paper-LKF configurations on {n} IMU samples "
          f"({n / 25 / 60:.0f} min at 25 Hz), one process, {rounds} interleaved rounds, "
          "median CPU time")
    print(f"sweep batched:    {nb:.1f} ns per configuration-step "
          f"({statistics.median(t_b):.2f} s; target <= 40: {'met' if nb <= 40 else 'MISSED'})")
    print(f"sweep one by one: {no:.1f} ns per configuration-step "
          f"({statistics.median(t_o):.2f} s); ratio {no / nb:.1f}x")
    print(f"agreement:        rows differ by {rel:.1e} relative at most (the figures of solve)")
    la = os.getloadavg()
    print(f"load average:     {la[0]:.2f} {la[1]:.2f} {la[2]:.2f} (on {os.cpu_count()} cores)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sample", type=Path, default=SAMPLE)
    ap.add_argument("--sim-minutes", type=float, default=20.0)
    ap.add_argument("--n", type=int, default=100)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--no-autotune", action="store_true")
    ap.add_argument("--batch-minutes", type=float, default=60.0)
    ap.add_argument("--batch-n", type=int, default=64)
    a = ap.parse_args()
    if a.batch_minutes > 0:
        with tempfile.TemporaryDirectory() as tmp:
            params = dataclasses.replace(SimParams(), seed=22, duration_s=60.0 * a.batch_minutes)
            simulate_run(Path(tmp) / "run", params)
            bench_batched(Path(tmp) / "run", a.batch_n)
    if (a.sample / "run.json").is_file():
        bench("shared sample", a.sample, a.n, a.jobs, not a.no_autotune)
    else:
        print(f"shared sample not found at {a.sample}: skipped")
    if a.sim_minutes > 0:
        with tempfile.TemporaryDirectory() as tmp:
            params = dataclasses.replace(SimParams(), seed=21, duration_s=60.0 * a.sim_minutes,
                                         outages=((400.0, 430.0),))
            t0 = time.perf_counter()
            simulate_run(Path(tmp) / "run", params)
            print(f"\nsimulated {a.sim_minutes:g} min (seed 21, one 30 s outage) in "
                  f"{time.perf_counter() - t0:.1f} s")
            bench(f"simulated {a.sim_minutes:g} min", Path(tmp) / "run", a.n, a.jobs,
                  not a.no_autotune)


if __name__ == "__main__":
    main()
