"""Augmented filter (fusion.nav.models) against the paper's LKF on the same recording, and timings.

Usage: .venv/bin/python scripts/bench_augmented.py [--run DIR] [--settings JSON]

DIR defaults to the shared sample ($FIELD_DATA_DIR/samples/theresienwiese-1998, FIELD_DATA_DIR
being ../shared/field-data beside the repository by default); it needs truth.csv. Prints, per
configuration (4 s carrier phase, 1 s carrier phase, 1 s pseudorange, 4 s carrier phase with
30 s and 45 s outages while driving): horizontal RMS / max and heading RMS while driving after
the rest phase for the paper's LKF, the augmented forward filter and the RTS-smoothed result,
the share of position errors within 2 sigma, the outage maxima, and the run times. Then the
time of a 1-hour 25 Hz synthetic recording (forward only and with the smoother).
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


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", type=Path, default=FIELD / "samples" / "theresienwiese-1998")
    ap.add_argument("--settings", default="{}", help="AugmentedSettings as JSON")
    a = ap.parse_args()
    st = AugmentedSettings.from_dict(json.loads(a.settings))
    if (a.run / "truth.csv").is_file():
        bench_recording(a.run, st)
    else:
        print(f"no recording with truth.csv at {a.run}: only the timing runs")
    print()
    bench_timing()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
