"""Sweep of the DAQ-to-GPS time sync (fusion.timing.timesync) on simulated time-reference
channels: DAQ rates 25/50/100 Hz, clock errors -100..+100 ppm (|ppm| < 5 included), analog
rise times 1-6 ms (with the simulator's analog fall tail, or a sharp fall as in the shared
sample), runs of 8-60 min, the marker separate / swallowing the PPS it overlaps / swallowing the
next PPS / merged with it, missing pulses.

Usage: .venv/bin/python scripts/sync_sweep.py [--phases 6] [--jobs 2] [--case SUBSTRING]
                                              [--markdown] [--points]

Every case is run at ``--phases`` start phases of the first sample against the PPS (spread over
one sample period; each with its own noise seed), since the phase decides which edge samples
fall on the analog rise. The channel is the one ``fusion.simulate.simulate_run`` writes
(``simulate_time_reference``: same samples, without the rest of the recording). Printed per
case: the worst |first-sample GPS time error|, the worst |clock error|, the fraction of points
whose errors are within 2 reported sigma (both), and the points where the channel cannot fix
the time to 1 ms / 5 ppm (2 sigma): those carry a timing note with the number, and the worst
error among the other points. Exit status 1 when a target is missed:

- at every point whose reported 2 sigma is within 1 ms / 5 ppm: |error| < 1 ms and < 5 ppm;
- at every point: the sync report states the limit when it is wider (a timing note);
- over all points: errors within 2 reported sigma at >= 95 %.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import math  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from concurrent.futures import ProcessPoolExecutor  # noqa: E402
from datetime import UTC, datetime, timedelta  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from fusion.simulate import SimParams  # noqa: E402
from fusion.simulate.run import simulate_time_reference  # noqa: E402
from fusion.timing.timesync import synchronise  # noqa: E402

START = datetime(1998, 5, 14, 10, 31, 7, tzinfo=UTC)

# (name, SimParams changes); duration_s in s, timeref_tau_s the analog rise (and, unless
# timeref_fall_tau_s says otherwise, fall tail) time constant
CASES: list[tuple[str, dict[str, Any]]] = [
    ("25 Hz, -100 ppm, 3 ms, 20 min",
     dict(sample_rate_hz=25.0, clock_ppm=-100.0, timeref_tau_s=0.003, duration_s=1200.0)),
    ("25 Hz, +100 ppm, 3 ms, 8 min",
     dict(sample_rate_hz=25.0, clock_ppm=100.0, timeref_tau_s=0.003, duration_s=480.0)),
    ("25 Hz, +38 ppm, 3 ms, 12 min",
     dict(sample_rate_hz=25.0, clock_ppm=38.0, timeref_tau_s=0.003, duration_s=720.0)),
    ("25 Hz, +38 ppm, 3 ms, sharp fall, 12 min",
     dict(sample_rate_hz=25.0, clock_ppm=38.0, timeref_tau_s=0.003, timeref_fall_tau_s=0.0,
          duration_s=720.0)),
    ("25 Hz, +15 ppm, 3 ms, 24 min, marker swallows the next PPS",
     dict(sample_rate_hz=25.0, clock_ppm=15.0, timeref_tau_s=0.003, duration_s=1440.0,
          marker_delay_s=0.93)),
    ("25 Hz, +15 ppm, 3 ms, sharp fall, 24 min, marker swallows the next PPS",
     dict(sample_rate_hz=25.0, clock_ppm=15.0, timeref_tau_s=0.003, timeref_fall_tau_s=0.0,
          duration_s=1440.0, marker_delay_s=0.93)),
    ("25 Hz, +7 ppm, 6 ms, 24 min",
     dict(sample_rate_hz=25.0, clock_ppm=7.0, timeref_tau_s=0.006, duration_s=1440.0)),
    ("25 Hz, +3 ppm, 3 ms, 60 min",
     dict(sample_rate_hz=25.0, clock_ppm=3.0, timeref_tau_s=0.003, duration_s=3600.0)),
    ("25 Hz, -2 ppm, 1 ms, 8 min",
     dict(sample_rate_hz=25.0, clock_ppm=-2.0, timeref_tau_s=0.001, duration_s=480.0)),
    ("25 Hz, -60 ppm, 1 ms, 60 min, marker swallows the PPS it overlaps",
     dict(sample_rate_hz=25.0, clock_ppm=-60.0, timeref_tau_s=0.001, duration_s=3600.0,
          marker_delay_s=0.05)),
    ("50 Hz, +4 ppm, 1 ms, 30 min",
     dict(sample_rate_hz=50.0, clock_ppm=4.0, timeref_tau_s=0.001, duration_s=1800.0)),
    ("50 Hz, -45 ppm, 2 ms, 8 min, marker merged with the next PPS",
     dict(sample_rate_hz=50.0, clock_ppm=-45.0, timeref_tau_s=0.002, duration_s=480.0,
          marker_delay_s=0.55)),
    ("50 Hz, +80 ppm, 6 ms, 40 min, 20 missing PPS and a 60 s gap",
     dict(sample_rate_hz=50.0, clock_ppm=80.0, timeref_tau_s=0.006, duration_s=2400.0,
          missing_pps=20, pps_gaps=((600.0, 660.0),))),
    ("100 Hz, +1 ppm, 1 ms, 8 min",
     dict(sample_rate_hz=100.0, clock_ppm=1.0, timeref_tau_s=0.001, duration_s=480.0)),
    ("100 Hz, -4 ppm, 3 ms, 20 min, sharp fall",
     dict(sample_rate_hz=100.0, clock_ppm=-4.0, timeref_tau_s=0.003, timeref_fall_tau_s=0.0,
          duration_s=1200.0)),
    ("100 Hz, -25 ppm, 2 ms, 15 min, 10 missing PPS, marker swallows the next PPS",
     dict(sample_rate_hz=100.0, clock_ppm=-25.0, timeref_tau_s=0.002, duration_s=900.0,
          missing_pps=10, marker_delay_s=0.93)),
    ("100 Hz, +100 ppm, 6 ms, 60 min",
     dict(sample_rate_hz=100.0, clock_ppm=100.0, timeref_tau_s=0.006, duration_s=3600.0)),
]


def point(case: dict[str, Any], phase: float, seed: int) -> dict[str, Any]:
    """One sweep point: the case with the first sample at ``phase`` (of a sample period) after
    an integer second of UTC, noise seed ``seed``."""
    rate = float(case["sample_rate_hz"])
    p = dataclasses.replace(SimParams(), seed=seed, rest0_s=120.0, rest1_s=20.0,
                            start_utc=START + timedelta(seconds=phase / rate), **case)
    tr = simulate_time_reference(p)
    t = time.perf_counter()
    cs = synchronise(tr.volts, tr.sample_rate_hz, tr.marker_utc)
    dt = time.perf_counter() - t
    err_t = cs.t0_gps_s - tr.t0_gps_s
    err_p = cs.clock_ppm - tr.clock_ppm
    z_t = abs(err_t) / cs.t0_sigma_s if cs.t0_sigma_s > 0 else math.inf
    z_p = abs(err_p) / cs.clock_ppm_sigma if cs.clock_ppm_sigma > 0 else math.inf
    return {
        "phase": phase, "seed": seed, "err_t_ms": err_t * 1e3, "err_ppm": err_p,
        "sigma_t_ms": cs.t0_sigma_s * 1e3, "sigma_ppm": cs.clock_ppm_sigma,
        "within_2sigma": bool(z_t <= 2.0 and z_p <= 2.0), "limited": not cs.sync_within_1ms,
        "noted": cs.timing_note is not None, "marker_ok": abs(cs.marker_t_gps_s
                                                              - tr.marker_start_t_gps_s) < 0.11,
        "rise_tau_ms": cs.rise_tau_s * 1e3, "seconds": dt,
    }


def _run(args: tuple[int, int, int]) -> tuple[int, dict[str, Any]]:
    ci, i, phases = args
    return ci, point(CASES[ci][1], (i + 0.5) / phases, seed=1000 * (ci + 1) + i)


def summarise(points: list[dict[str, Any]]) -> dict[str, Any]:
    det = [q for q in points if not q["limited"]]
    lim = [q for q in points if q["limited"]]
    return {
        "n": len(points),
        "worst_t_ms": max(abs(q["err_t_ms"]) for q in points),
        "worst_ppm": max(abs(q["err_ppm"]) for q in points),
        "within": sum(q["within_2sigma"] for q in points) / len(points),
        "n_limited": len(lim),
        "limited_2sigma_ms": max((2 * q["sigma_t_ms"] for q in lim), default=None),
        "worst_t_det_ms": max((abs(q["err_t_ms"]) for q in det), default=None),
        "worst_ppm_det": max((abs(q["err_ppm"]) for q in det), default=None),
        "unnoted": sum(q["limited"] and not q["noted"] for q in points),
        "marker_bad": sum(not q["marker_ok"] for q in points),
        "seconds": max(q["seconds"] for q in points),
    }


def _fmt(x: float | None, f: str) -> str:
    return "-" if x is None else format(x, f)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--phases", type=int, default=6, help="start phases per case (default 6)")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--case", default="", help="only cases whose name contains this")
    ap.add_argument("--markdown", action="store_true", help="print the table as Markdown")
    ap.add_argument("--points", action="store_true", help="print every point")
    a = ap.parse_args()
    chosen = [ci for ci, (name, _) in enumerate(CASES) if a.case in name]
    tasks = [(ci, i, a.phases) for ci in chosen for i in range(a.phases)]
    results: dict[int, list[dict[str, Any]]] = {ci: [] for ci in chosen}
    t0 = time.perf_counter()
    if a.jobs > 1:
        with ProcessPoolExecutor(a.jobs) as ex:
            for ci, res in ex.map(_run, tasks):
                results[ci].append(res)
    else:
        for task in tasks:
            ci, res = _run(task)
            results[ci].append(res)
    head = ("case", "points", "worst |t0 err| ms", "worst |clock err| ppm", "within 2 sigma",
            "limited by the data (2 sigma)", "worst |t0 err| / |clock err| elsewhere")
    rows = []
    all_pts: list[dict[str, Any]] = []
    ok = True
    for ci in chosen:
        pts = sorted(results[ci], key=lambda q: q["phase"])
        all_pts += pts
        s = summarise(pts)
        lim = (f"{s['n_limited']} (+-{s['limited_2sigma_ms']:.1f} ms)" if s["n_limited"]
               else "0")
        rows.append((CASES[ci][0], str(s["n"]), f"{s['worst_t_ms']:.2f}", f"{s['worst_ppm']:.2f}",
                     f"{100 * s['within']:.0f} %", lim,
                     f"{_fmt(s['worst_t_det_ms'], '.2f')} / {_fmt(s['worst_ppm_det'], '.2f')}"))
        if (s["worst_t_det_ms"] or 0.0) >= 1.0 or (s["worst_ppm_det"] or 0.0) >= 5.0:
            ok = False
        if s["unnoted"] or s["marker_bad"]:
            ok = False
        if a.points:
            for q in pts:
                print(f"  {CASES[ci][0][:40]:40s} phase {q['phase']:.3f}: t0 {q['err_t_ms']:+7.3f} "
                      f"+- {q['sigma_t_ms']:.3f} ms, clock {q['err_ppm']:+6.2f} +- "
                      f"{q['sigma_ppm']:.2f} ppm, tau {q['rise_tau_ms']:.2f} ms"
                      f"{' LIMITED' if q['limited'] else ''}"
                      f"{'' if q['within_2sigma'] else ' OUTSIDE 2 SIGMA'} ({q['seconds']:.1f} s)")
    within_all = sum(q["within_2sigma"] for q in all_pts) / max(len(all_pts), 1)
    if within_all < 0.95:
        ok = False
    if a.markdown:
        def cells(r: tuple[str, ...]) -> str:
            return "| " + " | ".join(c.replace("|", "\\|") for c in r) + " |"

        print(cells(head))
        print("|" + "---|" * len(head))
        for r in rows:
            print(cells(r))
    else:
        widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(head)]
        print("  ".join(h.ljust(w) for h, w in zip(head, widths, strict=True)))
        for r in rows:
            print("  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)))
    n_lim = sum(q["limited"] for q in all_pts)
    print(f"\n{len(all_pts)} points, {n_lim} limited by the data (a timing note with the number), "
          f"{100 * within_all:.1f} % within 2 reported sigma; "
          f"{time.perf_counter() - t0:.0f} s. Targets {'met' if ok else 'MISSED'}.")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
