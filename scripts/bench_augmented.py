"""Augmented filter (fusion.nav.models) against the paper's LKF on the same recording, and timings.

Usage: .venv/bin/python scripts/bench_augmented.py [--run DIR] [--settings JSON]
                                                    [--memory-minutes 60,120,240] [--memory-only]

DIR defaults to the shared sample ($FIELD_DATA_DIR/samples/theresienwiese-1998, FIELD_DATA_DIR
being ../shared/field-data beside the repository by default); it needs truth.csv. Prints, per
configuration (4 s carrier phase, 1 s carrier phase, 1 s pseudorange, 4 s carrier phase with
30 s and 45 s outages while driving): horizontal RMS / max and heading RMS while driving after
the rest phase for the paper's LKF, the augmented forward filter and the RTS-smoothed result,
the share of position errors within 2 sigma, the outage maxima, and the run times. Then the
time of a 1-hour 25 Hz synthetic recording (forward only and with the smoother), and the peak
memory of the whole chain with the augmented model and the smoother per recording length: a
simulated recording of each length (``--memory-minutes``) is written first, then a child process
loads, preprocesses and solves it; its peak RSS (``VmHWM``) is printed with the RSS after the
imports and after the preprocessing, and the growth per hour between the lengths.
"""

from __future__ import annotations

import os

os.environ["OPENBLAS_NUM_THREADS"] = "1"
os.environ.setdefault("MKL_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from fusion.evaluation.scores import filter_inputs, run_paper_lkf, score  # noqa: E402
from fusion.nav.models import AugmentedSettings, run_augmented  # noqa: E402
from fusion.nav.strapdown import integrate  # noqa: E402
from fusion.pipeline import load_recording, load_truth, parse_config, preprocess  # noqa: E402

FIELD = Path(os.environ.get("FIELD_DATA_DIR",
                          Path(__file__).resolve().parents[1].parent / "shared" / "field-data"))


def _fmt(s: dict) -> str:
    out = f"rms {s['horizontal_rms_m']:.4f} m  max {s['horizontal_max_m']:.3f} m  " \
          f"heading {s['heading_rms_deg']:.3f} deg"
    if "within_2sigma_position" in s:
        out += f"  in 2 sigma {100 * s['within_2sigma_position']:.1f} %"
    if s["outages"]:
        out += "  outage max " + ", ".join(f"{o['max_error_m']:.3f}" for o in s["outages"]) + " m"
    return out


def bench_recording(run_dir: Path, st: AugmentedSettings) -> None:
    t0 = time.perf_counter()
    pre = preprocess(load_recording(run_dir))
    truth = load_truth(run_dir / "truth.csv")
    print(f"{run_dir}: {pre.t_gps_s.size} samples, preprocess {time.perf_counter() - t0:.2f} s")
    print(f"settings: {json.dumps(st.to_dict())}")
    t_start = float(pre.t_gps_s[pre.imu.rest.end_idx])
    cases = [
        ("carrier phase, 4 s", {"update": {"every_s": 4}}, None),
        ("carrier phase, 1 s", {"update": {"every_s": 1}}, None),
        ("pseudorange, 1 s", {"update": {"every_s": 1}, "gps_solution": "pseudorange"}, None),
        ("carrier phase 4 s, outage 30 s", {"update": {"every_s": 4}},
         [(t_start + 100.0, t_start + 130.0)]),
        ("carrier phase 4 s, outage 45 s", {"update": {"every_s": 4}},
         [(t_start + 200.0, t_start + 245.0)]),
    ]
    for name, doc, outages in cases:
        cfg = parse_config(doc)
        inp = filter_inputs(pre, cfg, outages)
        t1 = time.perf_counter()
        lkf_nav = run_paper_lkf(inp, cfg)
        t2 = time.perf_counter()
        res = run_augmented(*inp.augmented_args(), st, smoother=True)
        t3 = time.perf_counter()
        print(f"\n== {name}  (LKF {1e3 * (t2 - t1):.0f} ms, augmented+RTS "
              f"{1e3 * (t3 - t2):.0f} ms; NHC {res.n_nhc}, ZUPT {res.n_zupt})")
        print("  paper LKF  ", _fmt(score(pre, truth, lkf_nav, None, inp.start_idx, outages)))
        print("  augmented  ", _fmt(score(pre, truth, res.nav, res.P_diag, inp.start_idx, outages)))
        if res.nav_smoothed is not None:
            print("  + RTS      ", _fmt(score(pre, truth, res.nav_smoothed, res.P_smoothed_diag,
                                              inp.start_idx, outages)))
        print(f"  NIS mean {np.nanmean(res.nis):.2f} (dof {np.sum(np.isfinite(inp.meas.z[0]))}); "
              f"bias at end: acc {res.bias[-1, :2]} m/s^2, gyro {res.bias[-1, 2]:.2e} rad/s")


def bench_timing() -> None:
    n, rate = 90000, 25.0
    rng = np.random.default_rng(0)
    dt = np.full(n, 1.0 / rate)
    f_b = np.column_stack([0.3 * np.sin(np.arange(n) / 200.0), np.full(n, 1.0)])
    w = np.full(n, 0.2)
    nav0 = np.array([0.0, 0.0, 5.0, 0.0, 0.0])
    truth = integrate(nav0, f_b, w, dt)
    k = np.arange(25, n, 25)
    z = np.full((k.size, 5), np.nan)
    z[:, :2] = truth[k, :2] + 0.01 * rng.normal(size=(k.size, 2))
    R = np.full((k.size, 5), 1e-4)
    args = (nav0, 0, f_b, w, dt, np.full(5, 1e-4), k, np.zeros(k.size), z, R)
    for smoother in (False, True):
        st = AugmentedSettings()
        run_augmented(*args, st, smoother=smoother)
        t0 = time.perf_counter()
        run_augmented(*args, st, smoother=smoother)
        print(f"1 h at 25 Hz (90000 samples, 1 s fixes), smoother={smoother}: "
              f"{time.perf_counter() - t0:.3f} s")


MEM_CHILD = """
import resource, sys, time
from pathlib import Path
from fusion.pipeline import load_recording, parse_config, preprocess, solve

def rss():
    # this process's own peak (VmHWM; ru_maxrss would carry the parent's peak across exec)
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmHWM:"):
                return float(line.split()[1]) / 1024.0
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0

run = Path(sys.argv[1])
r0 = rss()
t0 = time.perf_counter()
pre = preprocess(load_recording(run))
r1 = rss()
t1 = time.perf_counter()
solve(pre, parse_config({"model": "augmented", "smoother": True}))
print(r0, r1, rss(), t1 - t0, time.perf_counter() - t1)
"""


def bench_memory(minutes: list[float]) -> None:
    import dataclasses
    import subprocess
    import tempfile

    from fusion.simulate import SimParams, simulate_run

    print("\npeak memory, augmented + RTS, whole chain in a child process (load, preprocess, "
          "solve):")
    peaks = []
    for mins in minutes:
        with tempfile.TemporaryDirectory() as tmp:
            run = Path(tmp) / "run"
            simulate_run(run, dataclasses.replace(SimParams(), seed=23,
                                                  duration_s=60.0 * mins))
            env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]))
            out = subprocess.run([sys.executable, "-c", MEM_CHILD, str(run)], env=env,
                                 capture_output=True, text=True, check=True).stdout
            r0, r1, r2, t_pre, t_solve = (float(x) for x in out.split())
            peaks.append((mins, r2))
            print(f"{mins:5.0f} min: peak RSS {r2:6.0f} MiB (after imports {r0:.0f}, after "
                  f"preprocess {r1:.0f}; preprocess {t_pre:.1f} s, solve {t_solve:.1f} s)")
    if len(peaks) > 1:
        (m0, p0), (m1, p1) = peaks[0], peaks[-1]
        print(f"growth: {(p1 - p0) / ((m1 - m0) / 60.0):.0f} MiB per hour "
              f"({m0:g} -> {m1:g} min); target for 240 min <= 400 MiB: "
              f"{'met' if m1 >= 240 and p1 <= 400 else 'see the figure above'}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", type=Path, default=FIELD / "samples" / "theresienwiese-1998")
    ap.add_argument("--settings", default="{}", help="AugmentedSettings as JSON")
    ap.add_argument("--memory-minutes", default="60,120,240",
                    help="recording lengths of the memory measurement ('' for none)")
    ap.add_argument("--memory-only", action="store_true")
    a = ap.parse_args()
    minutes = [float(x) for x in a.memory_minutes.split(",") if x.strip()]
    if a.memory_only:
        bench_memory(minutes)
        return 0
    st = AugmentedSettings.from_dict(json.loads(a.settings))
    if (a.run / "truth.csv").is_file():
        bench_recording(a.run, st)
    else:
        print(f"no recording with truth.csv at {a.run}: only the timing runs")
    print()
    bench_timing()
    if minutes:
        bench_memory(minutes)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
