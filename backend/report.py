"""Downloads made from a solution's stored tables: the HTML report (fusion.report, plotly) and
the trajectory as GeoJSON (GIS) or KML (Google Earth).

The trajectories are in local NED about the recording's ``base_llh``; the exports convert them
to WGS-84 longitude / latitude (pymap3d, the same conversion the GPS processing uses).
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path
from typing import Any
from xml.sax.saxutils import escape

import numpy as np
import pyarrow.parquet as pq

from backend.config import Settings
from backend.db import Database
from backend.errors import AppError, not_found
from backend.schemas import RecordingPublic, SolutionPublic
from backend.storage import get_store, keys
from backend.store import recordings as rec_store
from backend.store import solutions as store

#: at most this many vertices in an exported line (every k-th IMU sample, ends kept)
MAX_VERTICES = 20_000


class _Tables:
    """A solution's stored tables by stem (local files; fetched from the store on first use)."""

    def __init__(self, settings: Settings, sol_id: str) -> None:
        self.store = get_store(settings)
        self.sol_id = sol_id

    def __truediv__(self, name: str) -> Path | None:
        try:
            return self.store.local_path(keys.result(self.sol_id, name))
        except FileNotFoundError:
            return None


def _read(path: Path | None) -> dict[str, np.ndarray] | None:
    if path is None or not path.is_file():
        return None
    tbl = pq.read_table(path)
    return {c: tbl.column(c).to_numpy(zero_copy_only=False).astype(np.float64)
            for c in tbl.column_names}


def _solution(db: Database, settings: Settings, sol_id: str) -> tuple[
        SolutionPublic, RecordingPublic, _Tables]:
    store.require_succeeded(db, sol_id)
    sol = store.get(db, sol_id)
    rec = rec_store.get(db, sol.recording_id)
    d = _Tables(settings, sol_id)
    if d / "series.parquet" is None:
        raise not_found("result table", "series")
    return sol, rec, d


def report_solution(db: Database, settings: Settings, sol_id: str) -> Any:
    from fusion.report import ReportSolution

    sol, rec, d = _solution(db, settings, sol_id)
    series = _read(d / "series.parquet")
    assert series is not None
    return ReportSolution(
        name=sol.name or sol.id[:8], config=sol.config, metrics=sol.metrics or {},
        series=series, gps=_read(d / "gps.parquet"), innovations=_read(d / "innovations.parquet"),
        recording=rec.name, t0_gps_s=rec.start_t_gps_s)


def solution_report_html(db: Database, settings: Settings, sol_id: str) -> str:
    from fusion.report import solution_report

    return solution_report(report_solution(db, settings, sol_id))


def comparison_report_html(db: Database, settings: Settings, ids: list[str],
                           baseline_id: str | None) -> str:
    from fusion.report import comparison_report

    ids = list(dict.fromkeys(ids))
    if len(ids) < 1:
        raise AppError(422, "validation_error", "solution_ids: at least one id",
                       [{"field": "solution_ids", "message": "at least one id"}])
    baseline = baseline_id or ids[0]
    if baseline not in ids:
        raise AppError(422, "validation_error", "baseline_id: must be one of solution_ids",
                       [{"field": "baseline_id", "message": "must be one of solution_ids"}])
    sols = [report_solution(db, settings, i) for i in ids]
    return comparison_report(sols, ids.index(baseline))


def _lonlat(db: Database, settings: Settings, sol_id: str, which: str) -> tuple[
        SolutionPublic, RecordingPublic, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(sol, rec, t_gps_s, lon, lat, h) of the fused or INS trajectory, thinned."""
    import pymap3d

    sol, rec, d = _solution(db, settings, sol_id)
    base = (rec.report or {}).get("recording", {}).get("base_llh")
    if not (isinstance(base, list) and len(base) == 3):
        raise AppError(409, "conflict", "the recording has no base position (base_llh)")
    tbl = pq.read_table(d / "series.parquet", columns=["t_gps_s", f"{which}_north_m",
                                                       f"{which}_east_m"])
    t = tbl.column("t_gps_s").to_numpy(zero_copy_only=False).astype(np.float64)
    n = tbl.column(f"{which}_north_m").to_numpy(zero_copy_only=False).astype(np.float64)
    e = tbl.column(f"{which}_east_m").to_numpy(zero_copy_only=False).astype(np.float64)
    ok = np.isfinite(n) & np.isfinite(e)
    t, n, e = t[ok], n[ok], e[ok]
    if t.size > MAX_VERTICES:
        idx = np.unique(np.linspace(0, t.size - 1, MAX_VERTICES).round().astype(np.int64))
        t, n, e = t[idx], n[idx], e[idx]
    lat, lon, h = pymap3d.ned2geodetic(n, e, np.zeros_like(n), float(base[0]), float(base[1]),
                                       float(base[2]))
    return sol, rec, t, np.asarray(lon), np.asarray(lat), np.asarray(h)


def trajectory_geojson(db: Database, settings: Settings, sol_id: str, which: str) -> bytes:
    """A FeatureCollection: the trajectory as one LineString (lon, lat, height) with the GPS
    times of its vertices in the properties."""
    sol, rec, t, lon, lat, h = _lonlat(db, settings, sol_id, which)
    coords = [[round(float(a), 9), round(float(b), 9), round(float(c), 3)]
              for a, b, c in zip(lon, lat, h, strict=True)]
    doc = {"type": "FeatureCollection", "features": [{
        "type": "Feature",
        "geometry": {"type": "LineString", "coordinates": coords},
        "properties": {"name": f"{sol.name} ({which})", "solution_id": sol.id,
                       "recording": rec.name, "trajectory": which,
                       "t_gps_s": [round(float(x), 3) for x in t]},
    }]}
    return json.dumps(doc, separators=(",", ":")).encode()


def _kml_coords(lon: Iterable[float], lat: Iterable[float]) -> str:
    return " ".join(f"{a:.9f},{b:.9f},0" for a, b in zip(lon, lat, strict=True))


def trajectory_kml(db: Database, settings: Settings, sol_id: str, which: str) -> bytes:
    """A KML document (Google Earth): the trajectory as a clamped-to-ground LineString."""
    sol, rec, _t, lon, lat, _h = _lonlat(db, settings, sol_id, which)
    name = escape(f"{sol.name} ({which}) — {rec.name}")
    colour = "ffb4771f" if which == "fused" else "ff2827d6"  # aabbggrr
    doc = (
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        '<kml xmlns="http://www.opengis.net/kml/2.2"><Document>'
        f"<name>{name}</name>"
        f'<Style id="track"><LineStyle><color>{colour}</color><width>3</width></LineStyle>'
        "</Style>"
        f"<Placemark><name>{name}</name><styleUrl>#track</styleUrl>"
        "<LineString><tessellate>1</tessellate><altitudeMode>clampToGround</altitudeMode>"
        f"<coordinates>{_kml_coords(lon, lat)}</coordinates></LineString></Placemark>"
        "</Document></kml>\n")
    return doc.encode()
