"""Benchmark of the readers and the simulator (prints its figures; no pass/fail).

    .venv/bin/python scripts/bench_readers.py [--runs 5] [DIR]

DIR defaults to $FIELD_DATA_DIR/samples/theresienwiese-1998 (FIELD_DATA_DIR defaults to
../shared/field-data beside the repository). Prints the median time (warm: one call first, so
imports and caches are not timed) of:

- ``read_daq`` on the sample's daq.txt repeated 5 times (about 90,000 lines; target 0.3 s);
- ``read_pos`` on an hour of 1-s epochs (3,600 lines; target 0.1 s);
- ``simulate_run`` of an hour at 25 Hz (float32 DAQ file; target 20 s; one run).
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
FIELD = Path(os.environ.get("FIELD_DATA_DIR", ROOT.parent / "shared" / "field-data"))


def _median_s(fn: Callable[[], Any], runs: int) -> float:
    fn()
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def _long_daq(run: Path, out: Path) -> Path:
    lines = (run / "daq.txt").read_text().splitlines()
    data = [s for s in lines if not s.startswith("#")]
    p = out / "daq.txt"
    p.write_text(lines[0] + "\n" + "\n".join(data * 5) + "\n")
    return p


def _hour_pos(run: Path, out: Path) -> Path:
    """The sample's antenna-1 file (calendar time columns) with its epochs repeated to an hour,
    one second apart."""
    from datetime import datetime, timedelta

    text = (run / "rover1_cp.pos").read_text().splitlines()
    head = [s for s in text if s.startswith("%")]
    rows = [s for s in text if s.strip() and not s.startswith("%")]
    t0 = datetime.strptime(" ".join(rows[0].split()[:2])[:19], "%Y/%m/%d %H:%M:%S")
    body = []
    for i in range(3600):
        tok = rows[i % len(rows)].split()
        t = t0 + timedelta(seconds=i)
        body.append(t.strftime("%Y/%m/%d %H:%M:%S.000 ") + " ".join(tok[2:]))
    p = out / "hour.pos"
    p.write_text("\n".join(head + body) + "\n")
    return p


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("dir", nargs="?", type=Path,
                    default=FIELD / "samples" / "theresienwiese-1998")
    a = ap.parse_args()
    from fusion.io.daq import read_daq
    from fusion.io.pos import read_pos
    from fusion.simulate import SimParams, simulate_run

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        daq = _long_daq(a.dir, out)
        n_daq = sum(1 for _ in daq.open()) - 1
        t_daq = _median_s(lambda: read_daq(daq, encoding="text"), a.runs)
        pos = _hour_pos(a.dir, out)
        t_pos = _median_s(lambda: read_pos(pos), a.runs)
        sim_dir = out / "sim"
        t0 = time.perf_counter()
        simulate_run(sim_dir, SimParams(duration_s=3600.0, encoding="float32"))
        t_sim = time.perf_counter() - t0
    load = os.getloadavg()[0]
    print(f"readers and simulator (medians of {a.runs} warm runs; load average {load:.1f})")
    print(f"  read_daq   {n_daq:7d} lines   {t_daq:7.3f} s  ({t_daq / n_daq * 1e6:.2f} us/line;"
          f" target 0.3 s: {'met' if t_daq <= 0.3 else f'missed by {t_daq / 0.3:.1f}x'})")
    print(f"  read_pos      3600 epochs  {t_pos:7.3f} s  (target 0.1 s: "
          f"{'met' if t_pos <= 0.1 else f'missed by {t_pos / 0.1:.1f}x'})")
    print(f"  simulate   1 h at 25 Hz    {t_sim:7.3f} s  (one run; target 20 s: "
          f"{'met' if t_sim <= 20 else f'missed by {t_sim / 20:.1f}x'})")


if __name__ == "__main__":
    main()
