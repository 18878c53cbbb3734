"""Command line: ``python -m fusion process RUN_DIR --out OUT_DIR [--config C] [--truth T]``
``python -m fusion report OUT_DIR [--html FILE]`` (a self-contained HTML report) and
``python -m fusion warmup`` (compile the numba kernels into the cache)."""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from fusion.errors import FusionError
from fusion.io import read_truth_csv
from fusion.jsonout import write_json
from fusion.pipeline import (
    TRAJECTORY_COLUMNS,
    Preprocessed,
    Solution,
    load_recording,
    parse_config,
    preprocess,
    solve,
    trajectory_columns,
)

#: printf formats of TRAJECTORY_COLUMNS (gps_week is a whole number)
_CSV_FORMATS = ("%.0f", "%.4f", "%.4f", "%.4f", "%.4f", "%.4f", "%.4f", "%.5f", "%.5f", "%.5f")
#: a non-finite value as printf writes it, one whole field: written as an empty field
_NON_FINITE = re.compile(r"(?<![^,\n])(?:nan|-?inf)(?=,|\r\n)")
_CSV_CHUNK_ROWS = 8192


def write_trajectory_csv(path: Path, sol: Solution, which: str) -> None:
    """fused.csv / ins.csv: one printf of many rows at a time (C formatting, no Python work
    per value); the same text as ``csv.writer`` with ``str.format`` per value wrote
    (``\r\n`` line ends, empty fields where a value is not finite)."""
    cols = trajectory_columns(sol, which)
    table = np.column_stack([np.asarray(cols[c], dtype=np.float64) for c in TRAJECTORY_COLUMNS])
    row_fmt = ",".join(_CSV_FORMATS) + "\r\n"
    with path.open("w", newline="") as fh:
        fh.write(",".join(TRAJECTORY_COLUMNS) + "\r\n")
        for a in range(0, table.shape[0], _CSV_CHUNK_ROWS):
            chunk = table[a:a + _CSV_CHUNK_ROWS]
            text = (row_fmt * chunk.shape[0]) % tuple(chunk.ravel().tolist())
            if not np.isfinite(chunk).all():
                # after a comma "nan" / "inf" / "-inf" is a whole field (no number starts so)
                text = text.replace(",nan", ",").replace(",inf", ",").replace(",-inf", ",")
                if not np.isfinite(chunk[:, 0]).all():
                    text = _NON_FINITE.sub("", text)
            fh.write(text)


def _dump(path: Path, doc: Any) -> None:
    write_json(path, doc)  # strict: no NaN / Infinity (null with a reason beside it)


OUTPUT_FILES = ("fused.csv", "ins.csv", "sync.json", "calibration.json", "gps.json",
                "metrics.json")


def _write_outputs(out: Path, write: Callable[[Path], None]) -> None:
    """All outputs or none: ``write`` fills a temp folder beside ``out``; the files then
    replace those of ``out`` (created when absent). A failure leaves ``out`` as it was."""
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-", dir=out.parent))
    try:
        write(tmp)
        if not out.exists():
            os.replace(tmp, out)
            return
        if not out.is_dir():
            raise NotADirectoryError(f"--out {out} exists and is not a folder")
        for f in sorted(tmp.iterdir()):
            os.replace(f, out / f.name)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _not_scored(cov: dict[str, Any] | None) -> str:
    """'; 65 s of outages, 12 s of float epochs not scored (no reference)' or ''."""
    un = (cov or {}).get("unscored_s") or {}
    labels = {"outages": "outages", "float_epochs": "float epochs",
              "segment_ends": "reference segment ends", "no_reference": "time outside the truth"}
    parts = [f"{v:,.0f} s of {labels.get(k, k.replace('_', ' '))}" for k, v in un.items()
             if isinstance(v, int | float) and v >= 0.5]
    return f"; {', '.join(parts)} not scored (no reference)" if parts else ""


def _summary_lines(m: dict[str, Any]) -> list[str]:
    lines = []
    cov = m.get("coverage") or {}
    if m.get("horizontal_rms_m") is not None:
        at = (f" at {cov['scored_epochs']:,} {cov['reference'].replace('_', '-')}"
              if cov.get("scored_epochs") is not None else f" vs {m['reference']}")
        lines.append(f"{m['horizontal_rms_m']:.3f} m RMS{at} while moving (95% "
                     f"{m['horizontal_p95_m']:.3f} m, max {m['horizontal_max_m']:.3f} m; "
                     f"INS alone RMS {m['ins_horizontal_rms_m']:.1f} m){_not_scored(cov)}")
    elif m.get("reference") == "none":
        lines.append("no reference (no truth, no carrier-phase solution): nothing scored")
    for est, label in (("fused", "smoothed" if m.get("estimate") == "smoothed" else "filter"),
                       ("forward", "forward filter")):
        w = (m.get("withheld") or {}).get(est)
        if est == "forward" and m.get("estimate") != "smoothed":
            continue
        if w and w.get("n_epochs"):
            lines.append(f"{label} at the {w['n_epochs']:,} {w['reference']}: "
                         f"{w['rms_m']:.3f} m RMS (95% {w['p95_m']:.3f} m, max "
                         f"{w['max_m']:.3f} m){_not_scored(w.get('coverage'))}")
    sc = m.get("self_checks") or {}
    for key, b in (sc.get("gnss_baseline") or {}).items():
        if b.get("rms_m") is not None and b.get("baseline_rms_m") is not None:
            lines.append(f"self-check {key}: {b['rms_m']:.3f} m RMS at {b['n_epochs']:,} "
                         f"withheld epochs, GNSS alone ({b['baseline']}) "
                         f"{b['baseline_rms_m']:.3f} m")
    for w in sc.get("warnings") or []:
        lines.append(f"warning [{w['code']}]: {w['message']}")
    return lines


def write_process_outputs(out: Path, pre: Preprocessed, sol: Solution,
                          t_start: float | None = None) -> None:
    """The ``process`` outputs (``OUTPUT_FILES``) of a solution, all or none."""
    metrics = dict(sol.metrics)
    metrics["config"] = sol.config

    def write(d: Path) -> None:
        write_trajectory_csv(d / "fused.csv", sol, "fused")
        write_trajectory_csv(d / "ins.csv", sol, "ins")
        _dump(d / "sync.json", pre.report["sync"])
        _dump(d / "calibration.json", pre.report["calibration"])
        _dump(d / "gps.json", pre.report["gps"])
        if t_start is not None:
            metrics["elapsed_s"] = time.perf_counter() - t_start
        _dump(d / "metrics.json", metrics)

    _write_outputs(out, write)


def cmd_process(args: argparse.Namespace) -> int:
    t_start = time.perf_counter()
    cfg_doc = json.loads(Path(args.config).read_text()) if args.config else None
    cfg = parse_config(cfg_doc)
    rec = load_recording(Path(args.run_dir))
    truth = read_truth_csv(Path(args.truth)) if args.truth else None
    pre = preprocess(rec)
    sol = solve(pre, cfg, truth=truth)
    out = Path(args.out)
    write_process_outputs(out, pre, sol, t_start)
    print(f"wrote {out}/{', '.join(OUTPUT_FILES)}")
    for line in _summary_lines(sol.metrics):
        print(line)
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m fusion", description=__doc__)
    sub = ap.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("process", help="process a run folder (run.json + the files it names)")
    p.add_argument("run_dir")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--config", help="filter configuration JSON (defaults: the paper's)")
    p.add_argument("--truth", help="truth.csv to score against (else the carrier-phase DGPS)")
    r = sub.add_parser("report", help="write a self-contained HTML report of a process output")
    r.add_argument("out_dir", help="the folder `process --out` wrote")
    r.add_argument("--html", help="report file (default: OUT_DIR/report.html)")
    sub.add_parser("warmup", help="compile every numba kernel into the cache before a run needs it")
    args = ap.parse_args(argv)
    try:
        if args.cmd == "report":
            return cmd_report(args)
        if args.cmd == "warmup":
            from fusion.warmup import main as warmup_main

            return warmup_main()
        return cmd_process(args)
    except FusionError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except (OSError, json.JSONDecodeError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


def cmd_report(args: argparse.Namespace) -> int:
    """``report OUT_DIR``: the self-contained HTML report of a ``process`` output folder."""
    from fusion.report import write_out_dir_report

    path = write_out_dir_report(Path(args.out_dir), Path(args.html) if args.html else None)
    print(f"wrote {path}")
    return 0
