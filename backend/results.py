"""Series tables (Parquet via pyarrow) in the store and their JSON view for the API.

    processed/<recording_id>/<series>.parquet   preprocessed series of a recording
    results/<solution_id>/series.parquet        per-IMU-sample solution table
                         /gps.parquet, /innovations.parquet,
                         /trajectory_fused.parquet, /trajectory_ins.parquet

(keys of backend.storage: under DATA_DIR, or in the bucket of STORAGE_URL)
"""

from __future__ import annotations

import math
import os
import shutil
import uuid
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from backend.storage import ObjectStore
from fusion.jsonout import finite_json

T = "t_gps_s"
TRAJECTORY_COLUMNS = ["gps_week", "gps_sow", "north_m", "east_m", "v_north_m_s", "v_east_m_s",
                      "heading_deg", "sd_north_m", "sd_east_m", "sd_heading_deg"]


def json_safe(x: Any) -> Any:
    """Strict JSON values (``fusion.jsonout.finite_json``): numpy -> Python, NaN/inf -> None
    with ``<key>_null_reason`` beside it in objects, recursively."""
    return finite_json(x)


def table_from_columns(cols: Mapping[str, Any]) -> pa.Table:
    arrays = {}
    n = None
    for k, v in cols.items():
        a = np.asarray(v)
        if a.ndim != 1:
            raise ValueError(f"column {k!r} is not one-dimensional (shape {a.shape})")
        if n is not None and len(a) != n:
            raise ValueError(f"column {k!r} has {len(a)} rows, expected {n}")
        n = len(a)
        arrays[k] = a
    return pa.table(arrays)


def write_tables(final_dir: Path, tables: Mapping[str, Mapping[str, Any]]) -> None:
    """Write {file stem: columns} into ``final_dir`` atomically (temp folder, then rename)."""
    tmp = final_dir.with_name(f".{final_dir.name}.{uuid.uuid4().hex}")
    tmp.mkdir(parents=True)
    try:
        for stem, cols in tables.items():
            pq.write_table(table_from_columns(cols), tmp / f"{stem}.parquet", compression="zstd")
        if final_dir.exists():
            shutil.rmtree(final_dir)
        os.replace(tmp, final_dir)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def store_tables(store: ObjectStore, prefix: str, tables: Mapping[str, Mapping[str, Any]],
                 work_dir: Path) -> None:
    """Write {file stem: columns} under the store's ``prefix`` (``results/<id>/``): the files
    are made in ``work_dir`` (a temp folder of this host, removed after), then stored."""
    work_dir.mkdir(parents=True)
    try:
        for stem, cols in tables.items():
            pq.write_table(table_from_columns(cols), work_dir / f"{stem}.parquet",
                           compression="zstd")
        store.put_tree(prefix, work_dir)
    finally:
        shutil.rmtree(work_dir, ignore_errors=True)


def parquet_columns(path: Path) -> tuple[list[str], int]:
    meta = pq.read_metadata(path)
    return list(meta.schema.names), meta.num_rows


def csv_lines(path: Path, columns: list[str], batch_rows: int = 4096) -> Iterator[bytes]:
    """Stream a Parquet table as CSV (header first), batch by batch."""
    yield (",".join(columns) + "\n").encode()
    pf = pq.ParquetFile(path)
    for batch in pf.iter_batches(batch_size=batch_rows, columns=columns):
        arrs = [batch.column(c).to_numpy(zero_copy_only=False) for c in columns]
        lines = []
        for row in zip(*arrs, strict=True):
            lines.append(",".join(_fmt(v) for v in row))
        yield ("\n".join(lines) + "\n").encode()


def _fmt(v: Any) -> str:
    if isinstance(v, np.integer | int):
        return str(int(v))
    f = float(v)
    if not math.isfinite(f):
        return ""
    return repr(f) if abs(f) >= 1e5 else f"{f:.6f}".rstrip("0").rstrip(".") or "0"
