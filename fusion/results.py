"""The result types every stage hands on: ``Preprocessed`` (a recording ready for filtering),
``Alignment``, ``FilterOutput`` and ``Solution``, and the column builders of their series.

They live low in the package so that no stage imports the orchestration (``fusion.pipeline``)
for a type. ``pre.report`` / ``sol.metrics`` are JSON-safe dicts; ``pre.series`` and
``sol.series`` / ``sol.gps`` / ``sol.innovations`` are dicts of equal-length numpy columns,
each with ``t_gps_s``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from fusion.gnss.track import GpsTrack
from fusion.io import RunMeta
from fusion.nav.kalman import LkfResult
from fusion.sensors.calibration import CalibratedImu
from fusion.timing.ticksync import TickSync
from fusion.timing.timebase import t_gps_s_to_week_sow
from fusion.timing.timesync import ClockSync

FloatArray = npt.NDArray[np.float64]
Progress = Callable[[str, float], None]

__all__ = ["TRAJECTORY_COLUMNS", "Alignment", "FilterOutput", "Preprocessed", "Progress",
           "Solution", "noop_progress", "track_series", "trajectory_columns"]

TRAJECTORY_COLUMNS = (
    "gps_week", "gps_sow", "north_m", "east_m", "v_north_m_s", "v_east_m_s", "heading_deg",
    "sd_north_m", "sd_east_m", "sd_heading_deg",
)


def noop_progress(phase: str, fraction: float) -> None:
    return None


@dataclass(frozen=True)
class Preprocessed:
    run: RunMeta
    sync: ClockSync | TickSync
    t_gps_s: FloatArray
    imu: CalibratedImu
    tracks: dict[str, GpsTrack]
    report: dict[str, Any]
    series: dict[str, dict[str, FloatArray]]


def track_series(tr: GpsTrack) -> dict[str, FloatArray]:
    out: dict[str, FloatArray] = {
        "t_gps_s": tr.t_gps_s,
        "north_m": tr.p_ned_m[:, 0],
        "east_m": tr.p_ned_m[:, 1],
        "down_m": tr.p_ned_m[:, 2],
        "heading_deg": np.degrees(tr.psi_rad) % 360.0,
        "q": tr.q.astype(np.float64),
        "sd_north_m": tr.sd_n_m,
        "sd_east_m": tr.sd_e_m,
    }
    if tr.ant1_ned_m is not None:
        out["ant1_north_m"] = tr.ant1_ned_m[:, 0]
        out["ant1_east_m"] = tr.ant1_ned_m[:, 1]
    if tr.ant2_ned_m is not None:
        out["ant2_north_m"] = tr.ant2_ned_m[:, 0]
        out["ant2_east_m"] = tr.ant2_ned_m[:, 1]
    if tr.baseline_error_m is not None and tr.baseline_length_m is not None:
        out["baseline_length_m"] = tr.baseline_length_m
        out["baseline_error_m"] = tr.baseline_error_m
    return out


@dataclass(frozen=True)
class Solution:
    config: dict[str, Any]
    series: dict[str, FloatArray]
    gps: dict[str, FloatArray]
    innovations: dict[str, FloatArray]
    metrics: dict[str, Any]
    lkf: LkfResult | None = None


@dataclass(frozen=True)
class Alignment:
    nav0: FloatArray  # [north, east, v_north, v_east, psi]
    start_idx: int
    sd: FloatArray  # (5,) one-sigma uncertainty of nav0
    source: str


@dataclass
class FilterOutput:
    """What any filter engine hands back to ``solve`` (rows = IMU samples / GPS updates)."""

    nav: FloatArray  # (n,5) forward estimate
    P_diag: FloatArray  # (n,5)
    innov: FloatArray  # (m,5)
    S_diag: FloatArray  # (m,5)
    nis: FloatArray  # (m,)
    nav_smoothed: FloatArray | None = None
    P_smoothed_diag: FloatArray | None = None
    lkf: LkfResult | None = None
    extra_series: dict[str, FloatArray] = field(default_factory=dict)
    extra_metrics: dict[str, Any] = field(default_factory=dict)


def trajectory_columns(sol: Solution, which: str = "fused") -> dict[str, npt.NDArray[Any]]:
    """The CLI's trajectory table: one row per IMU sample."""
    if which not in ("fused", "ins"):
        raise ValueError(f"which must be 'fused' or 'ins', got {which!r}")
    s = sol.series
    week, sow = t_gps_s_to_week_sow(s["t_gps_s"])
    nan = np.full(s["t_gps_s"].size, np.nan)
    fused = which == "fused"
    return {
        "gps_week": week,
        "gps_sow": sow,
        "north_m": s[f"{which}_north_m"],
        "east_m": s[f"{which}_east_m"],
        "v_north_m_s": s[f"{which}_v_north_m_s"],
        "v_east_m_s": s[f"{which}_v_east_m_s"],
        "heading_deg": s[f"{which}_heading_deg"],
        "sd_north_m": s["sd_north_m"] if fused else nan,
        "sd_east_m": s["sd_east_m"] if fused else nan,
        "sd_heading_deg": s["sd_heading_deg"] if fused else nan,
    }
