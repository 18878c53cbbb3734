"""Command line: ``python -m fusion process RUN_DIR --out OUT_DIR [--config C] [--truth T]``."""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from fusion.errors import FusionError
from fusion.io import read_truth_csv
from fusion.pipeline import (
    TRAJECTORY_COLUMNS,
    Solution,
    load_recording,
    parse_config,
    preprocess,
    solve,
    trajectory_columns,
)


def write_trajectory_csv(path: Path, sol: Solution, which: str) -> None:
    cols = trajectory_columns(sol, which)
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(TRAJECTORY_COLUMNS)
        arrays = [cols[c] for c in TRAJECTORY_COLUMNS]
        fmts = ["{:d}", "{:.4f}"] + ["{:.4f}"] * 5 + ["{:.5f}"] * 3
        for row in zip(*arrays, strict=True):
            out = []
            for fmt, v in zip(fmts, row, strict=True):
                fv = float(v)
                out.append("" if not math.isfinite(fv) else fmt.format(int(v) if fmt == "{:d}"
                                                                         else fv))
            w.writerow(out)


def _json_default(o: Any) -> Any:
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating):
        return None if not np.isfinite(o) else float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def _dump(path: Path, doc: Any) -> None:
    path.write_text(json.dumps(doc, indent=2, default=_json_default, allow_nan=False) + "\n")


def cmd_process(args: argparse.Namespace) -> int:
    t_start = time.perf_counter()
    cfg_doc = json.loads(Path(args.config).read_text()) if args.config else None
    cfg = parse_config(cfg_doc)
    rec = load_recording(Path(args.run_dir))
    pre = preprocess(rec)
    truth = read_truth_csv(Path(args.truth)) if args.truth else None
    sol = solve(pre, cfg, truth=truth)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    write_trajectory_csv(out / "fused.csv", sol, "fused")
    write_trajectory_csv(out / "ins.csv", sol, "ins")
    _dump(out / "sync.json", pre.report["sync"])
    _dump(out / "calibration.json", pre.report["calibration"])
    _dump(out / "gps.json", pre.report["gps"])
    metrics = dict(sol.metrics)
    metrics["config"] = sol.config
    metrics["elapsed_s"] = time.perf_counter() - t_start
    _dump(out / "metrics.json", metrics)
    m = sol.metrics
    print(f"wrote {out}/fused.csv, ins.csv, sync.json, metrics.json")
    if m.get("horizontal_rms_m") is not None:
        print(f"horizontal error vs {m['reference']} while driving: "
              f"RMS {m['horizontal_rms_m']:.3f} m, 95% {m['horizontal_p95_m']:.3f} m, "
              f"max {m['horizontal_max_m']:.3f} m; INS alone RMS "
              f"{m['ins_horizontal_rms_m']:.1f} m")
    for est, label in (("fused", "smoothed" if m.get("estimate") == "smoothed" else "filter"),
                       ("forward", "forward filter")):
        w = (m.get("withheld") or {}).get(est)
        if est == "forward" and m.get("estimate") != "smoothed":
            continue
        if w and w.get("n_epochs"):
            print(f"{label} at the {w['n_epochs']} {w['reference']}: RMS {w['rms_m']:.3f} m, "
                  f"95% {w['p95_m']:.3f} m, max {w['max_m']:.3f} m")
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m fusion", description=__doc__)
    sub = ap.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("process", help="process a run folder (run.json + the files it names)")
    p.add_argument("run_dir")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--config", help="filter configuration JSON (defaults: the paper's)")
    p.add_argument("--truth", help="truth.csv to score against (else the carrier-phase DGPS)")
    args = ap.parse_args(argv)
    try:
        return cmd_process(args)
    except FusionError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except (OSError, json.JSONDecodeError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
