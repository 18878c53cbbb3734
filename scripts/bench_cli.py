"""Benchmark of the warm CLI on the 12-minute simulated sample (prints its figures).

    .venv/bin/python scripts/bench_cli.py [--runs 5] [DIR]

DIR defaults to $FIELD_DATA_DIR/samples/theresienwiese-1998 (FIELD_DATA_DIR defaults to
../shared/field-data beside the repository). Prints:

- the whole process ``python -m fusion process DIR --out <tmp>``: median wall and CPU time of
  ``--runs`` runs after one warm-up run (run ``python -m fusion warmup`` once before, so that
  numba's cache is in place), against the 1 s target;
- in process (imports excluded): the median time of reading and of preprocessing the sample;
- the spline velocity of the sample's carrier-phase track (antenna 1) with the smoothing chosen
  by the Reinsch-form cross-validation and by the reference through scipy's fits
  (``cv="bspline"``), interleaved, medians, and their ratio.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
FIELD = Path(os.environ.get("FIELD_DATA_DIR", ROOT.parent / "shared" / "field-data"))
TARGET_S = 1.0


def _cli_once(run: Path, out: Path) -> tuple[float, float]:
    """Wall and CPU seconds of one ``python -m fusion process`` (the child's own CPU)."""
    before = os.times()
    t0 = time.perf_counter()
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    subprocess.run([sys.executable, "-m", "fusion", "process", str(run), "--out", str(out)],
                   cwd=ROOT, env=env, check=True, stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    after = os.times()
    cpu = (after.children_user - before.children_user) + (after.children_system
                                                          - before.children_system)
    return wall, cpu


def _median_time(fn, runs: int) -> float:
    ts = []
    for _ in range(runs):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("run", nargs="?", type=Path,
                    default=FIELD / "samples" / "theresienwiese-1998")
    ap.add_argument("--runs", type=int, default=5)
    args = ap.parse_args()
    run: Path = args.run
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out"
        _cli_once(run, out)  # warm-up: page cache, numba's cache loaded once
        walls, cpus = zip(*(_cli_once(run, out) for _ in range(args.runs)), strict=True)
        wall, cpu = statistics.median(walls), statistics.median(cpus)
        elapsed = json.loads((out / "metrics.json").read_text()).get("elapsed_s")
    verdict = "met" if wall <= TARGET_S else f"missed by {wall / TARGET_S:.1f}x"
    print(f"{'warm CLI: python -m fusion process (wall)':<48s} {wall:7.3f} s   "
          f"target {TARGET_S:g} s: {verdict}")
    print(f"{'warm CLI: python -m fusion process (CPU)':<48s} {cpu:7.3f} s")
    if elapsed is not None:
        print(f"{'  of which the chain (metrics.json elapsed_s)':<48s} {float(elapsed):7.3f} s")

    from fusion.gnss import track as gps
    from fusion.io.pos import read_pos
    from fusion.pipeline import load_recording, preprocess

    rec = load_recording(run)
    preprocess(rec)  # warm
    t_read = _median_time(lambda: load_recording(run), args.runs)
    t_pre = _median_time(lambda: preprocess(rec), args.runs)
    print(f"{'in process: read the recording':<48s} {t_read:7.3f} s")
    print(f"{'in process: preprocess (sync, calibration, GPS)':<48s} {t_pre:7.3f} s")

    s = read_pos(run / "rover1_cp.pos")
    base = (float(s.lat_deg[0]), float(s.lon_deg[0]), float(s.h_m[0]))
    p = gps.to_local_ned(s.lat_deg, s.lon_deg, s.h_m, base)
    sd = np.hypot(s.sd_n_m, s.sd_e_m)
    new_t, old_t = [], []
    for _ in range(args.runs):  # interleaved
        t0 = time.perf_counter()
        v_new = gps.velocity_spline(s.t_gps_s, p, sd_m=sd)
        new_t.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        v_old = gps.velocity_spline(s.t_gps_s, p, sd_m=sd, cv="bspline")
        old_t.append(time.perf_counter() - t0)
    tn, to = statistics.median(new_t), statistics.median(old_t)
    ok = np.isfinite(v_new) & np.isfinite(v_old)
    rms = float(np.sqrt(np.mean((v_new[ok] - v_old[ok]) ** 2)))
    print(f"{'spline velocity, 1 track: Reinsch-form CV':<48s} {tn:7.3f} s")
    print(f"{'spline velocity, 1 track: scipy-fit CV (reference)':<48s} {to:7.3f} s   "
          f"ratio {to / tn:.1f}x, velocities differ by {rms:.1e} m/s RMS")


if __name__ == "__main__":
    main()
