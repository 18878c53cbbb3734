"""Recording + configuration -> solution. What the service's jobs and the CLI call.

    rec = load_recording(run_dir)            # readers: InputFormatError names file/line/field
    pre = preprocess(rec)                    # sync, calibration, GPS tracks: ProcessingError
    cfg = parse_config({...})                # fusion.config: ConfigError names the key
    sol = solve(pre, cfg, truth=None)        # LKF (section V) + INS alone + metrics

``pre.report`` / ``sol.metrics`` are JSON-safe dicts; ``pre.series`` and ``sol.series`` /
``sol.gps`` / ``sol.innovations`` are dicts of equal-length numpy columns, each with
``t_gps_s``. Column names are listed in docs/formats-out.md and in the functions below.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from fusion import __version__
from fusion.calibration import CalibratedImu, calibrate_imu
from fusion.config import FilterConfig
from fusion.config import default_config_dict as default_config_dict  # re-export
from fusion.config import parse_config as parse_config  # re-export
from fusion.errors import InputFormatError, ProcessingError
from fusion.gps import (
    GpsTrack,
    single_antenna_track,
    two_antenna_track,
)
from fusion.io import (
    Calibration,
    DaqRecord,
    PosSolution,
    RunMeta,
    read_calibration,
    read_daq,
    read_pos,
    read_run,
)
from fusion.io.run import check_relative_name
from fusion.io.truth import Truth, read_truth_csv
from fusion.kalman import LkfResult, run_lkf
from fusion.measurements import build_measurements, outage_windows
from fusion.metrics import error_metrics, nis_diagnostics, sigma_honesty, whiteness, wrap_pi
from fusion.models import run_augmented
from fusion.models.rest_floors import apply_rest_floors, rest_noise_floors
from fusion.smoother import rts_smooth
from fusion.strapdown import integrate
from fusion.timebase import t_gps_s_to_week_sow
from fusion.timesync import ClockSync, synchronise
from fusion.withheld import withheld_errors

if TYPE_CHECKING:
    from fusion.imulog import TickSync
    from fusion.imulog_bundle import ImuLogBundle

FloatArray = npt.NDArray[np.float64]
Progress = Callable[[str, float], None]

__all__ = [
    "Recording", "Preprocessed", "Solution", "load_recording", "preprocess", "solve",
    "parse_config", "default_config_dict", "trajectory_columns", "load_truth",
    "TRAJECTORY_COLUMNS",
]

TRAJECTORY_COLUMNS = (
    "gps_week", "gps_sow", "north_m", "east_m", "v_north_m_s", "v_east_m_s", "heading_deg",
    "sd_north_m", "sd_east_m", "sd_heading_deg",
)
IMU_CHANNELS = ("acc_x", "acc_y", "acc_z", "gyro_x", "gyro_y", "gyro_z", "temperature")


def _noop(phase: str, fraction: float) -> None:
    return None


# --------------------------------------------------------------------------- recording


@dataclass(frozen=True)
class Recording:
    run: RunMeta
    daq: DaqRecord
    calibration: Calibration
    gps: dict[str, dict[str, PosSolution]]  # kind -> antenna_1/antenna_2 -> solution
    display_names: dict[str, str] = field(default_factory=dict)


def _named(
    run_dir: Path, name: str, display_names: dict[str, str], field_: str
) -> tuple[Path, str]:
    check_relative_name(name, source="run.json", field_name=field_)
    p = run_dir / name
    if not p.is_file():
        raise InputFormatError(f"names {name!r}, which is not among the recording's files",
                               file="run.json", field=field_)
    return p, display_names.get(name, name)


def load_recording(
    run_dir: Path | str, display_names: dict[str, str] | None = None
) -> Recording | ImuLogBundle:
    """Read a recording folder; every format error names file, line and field.

    A folder holds either ``run.json`` (the paper's DAQ in volts + DGPS .pos files, formats
    README sections 1-5) or ``imulog.json`` (a timestamped IMU log + RTKLIB solution, section 6;
    see docs/real-data.md).
    """
    run_dir = Path(run_dir)
    names = dict(display_names or {})
    run_path = run_dir / "run.json"
    imulog_path = run_dir / "imulog.json"
    if imulog_path.is_file():
        if run_path.is_file():
            raise InputFormatError(
                "a recording has either run.json (DAQ in volts) or imulog.json (timestamped IMU "
                "log), not both", file="imulog.json")
        from fusion.imulog_bundle import read_imulog_bundle

        return read_imulog_bundle(run_dir, names)
    if not run_path.is_file():
        raise InputFormatError(
            "run.json is missing: a recording needs its metadata file (run.json, or imulog.json "
            "for a timestamped IMU log)", file="run.json")
    run = read_run(run_path, display_name=names.get("run.json", "run.json"))
    p, shown = _named(run_dir, run.daq_file, names, "daq_file")
    daq = read_daq(p, encoding=run.daq_encoding, channels=run.daq_channels, display_name=shown)
    p, shown = _named(run_dir, run.calibration_file, names, "calibration_file")
    cal = read_calibration(p, display_name=shown)
    gps: dict[str, dict[str, PosSolution]] = {}
    for kind, ants in run.gps_files.items():
        gps[kind] = {}
        for ant, fname in ants.items():
            p, shown = _named(run_dir, fname, names, f"gps_files.{kind}.{ant}")
            gps[kind][ant] = read_pos(p, display_name=shown)
    return Recording(run=run, daq=daq, calibration=cal, gps=gps, display_names=names)


def load_truth(path: Path | str) -> Truth:
    return read_truth_csv(path)


# --------------------------------------------------------------------------- preprocessing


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


def preprocess(rec: Recording | ImuLogBundle, progress: Progress | None = None) -> Preprocessed:
    """Time sync (PPS/marker), calibration with turn-on biases, and the GPS tracks."""
    progress = progress or _noop
    if not isinstance(rec, Recording):
        from fusion.imulog_bundle import preprocess_imulog_bundle

        return preprocess_imulog_bundle(rec, progress)
    run = rec.run
    daq_name = rec.display_names.get(run.daq_file, run.daq_file)
    progress("sync", 0.05)
    try:
        sync = synchronise(rec.daq.channel("time_reference"), run.sample_rate_hz, run.marker_utc)
    except ProcessingError as exc:
        raise ProcessingError(exc.message, file=daq_name) from exc
    n = rec.daq.n_scans
    t_gps_s = sync.t_gps_s(n)
    progress("calibration", 0.3)
    volts = {ch: rec.daq.channel(ch) for ch in IMU_CHANNELS if ch in rec.daq.channels}
    try:
        imu = calibrate_imu(volts, t_gps_s - t_gps_s[0], rec.calibration, sync.rate_hz,
                            run.base_llh[0])
    except ProcessingError as exc:
        raise ProcessingError(exc.message, file=daq_name) from exc
    progress("gps", 0.6)
    tracks: dict[str, GpsTrack] = {}
    for kind, ants in rec.gps.items():
        if "antenna_2" in ants:
            tr = two_antenna_track(ants["antenna_1"], ants["antenna_2"], run.base_llh,
                                   float(run.antenna_baseline_m or 0.0),
                                   run.antenna_1_to_2_azimuth_in_body_deg)
        else:
            tr = single_antenna_track(ants["antenna_1"], run.base_llh)
        t0, t1 = t_gps_s[0], t_gps_s[-1]
        inside = (tr.t_gps_s >= t0) & (tr.t_gps_s <= t1)
        if not np.any(inside):
            fname = rec.display_names.get(run.gps_files[kind]["antenna_1"],
                                          run.gps_files[kind]["antenna_1"])
            raise ProcessingError(
                f"the {kind} solution ({tr.t_gps_s[0]:.0f}..{tr.t_gps_s[-1]:.0f} s GPS) does not "
                f"overlap the DAQ recording ({t0:.0f}..{t1:.0f} s GPS, labelled by run.json "
                f"marker_utc {run.marker_utc.isoformat()}): wrong marker_utc or GPS files of "
                "another session?", file=fname)
        tracks[kind] = tr
    progress("report", 0.9)
    week0, sow0 = t_gps_s_to_week_sow(t_gps_s[0])
    report: dict[str, Any] = {
        "recording": {
            "n_samples": int(n),
            "duration_s": float(t_gps_s[-1] - t_gps_s[0]),
            "start_t_gps_s": float(t_gps_s[0]),
            "start_gps_week": int(week0),
            "start_gps_sow": float(sow0),
            "sample_rate_hz": float(run.sample_rate_hz),
            "base_llh": list(run.base_llh),
            "marker_utc": run.marker_utc.isoformat().replace("+00:00", "Z"),
            "gps_solutions": sorted(tracks),
            "fusion_version": __version__,
        },
        "sync": sync.to_dict(),
        "calibration": imu.report,
        "gps": {kind: tr.to_dict() for kind, tr in tracks.items()},
    }
    imu_series: dict[str, FloatArray] = {"t_gps_s": t_gps_s}
    for ch, v in volts.items():
        imu_series[f"{ch}_V"] = v
    for i, ax in enumerate("xyz"):
        imu_series[f"f_{ax}_m_s2"] = imu.f_b_m_s2[:, i]
        imu_series[f"omega_{ax}_deg_s"] = imu.omega_b_deg_s[:, i]
    imu_series["temperature_degC"] = imu.temperature_degC
    series: dict[str, dict[str, FloatArray]] = {
        "imu": imu_series,
        "time_reference": {"t_gps_s": t_gps_s,
                           "time_reference_V": rec.daq.channel("time_reference")},
    }
    for kind, tr in tracks.items():
        series[f"gps_{kind}"] = track_series(tr)
    progress("done", 1.0)
    return Preprocessed(run=run, sync=sync, t_gps_s=t_gps_s, imu=imu, tracks=tracks,
                        report=report, series=series)


# --------------------------------------------------------------------------- solving


@dataclass(frozen=True)
class Solution:
    config: dict[str, Any]
    series: dict[str, FloatArray]
    gps: dict[str, FloatArray]
    innovations: dict[str, FloatArray]
    metrics: dict[str, Any]
    lkf: LkfResult | None = None


def _circmean(a: FloatArray) -> float:
    return float(np.arctan2(np.nanmean(np.sin(a)), np.nanmean(np.cos(a))))


@dataclass(frozen=True)
class Alignment:
    nav0: FloatArray  # [north, east, v_north, v_east, psi]
    start_idx: int
    sd: FloatArray  # (5,) one-sigma uncertainty of nav0
    source: str


def _effective_n(n: int, interval_s: float, corr_s: float = 30.0) -> float:
    """Independent samples in n epochs of errors correlated over ~corr_s (GPS multipath)."""
    return max(1.0, n * interval_s / corr_s)


def _initial_state(pre: Preprocessed, tr: GpsTrack) -> Alignment:
    """Align from GPS at the end of the rest phase (position and baseline heading).

    The mean of the last minute of rest epochs at the best quality available; its uncertainty
    (from the reported sd, allowing for time-correlated GPS errors) enters P0 so that a poor
    alignment (a pseudorange baseline heading) is not trusted as if it were exact.
    """
    i0 = pre.imu.rest.end_idx
    t_end = pre.t_gps_s[i0]
    t_begin = pre.t_gps_s[pre.imu.rest.start_idx]
    ok = np.isfinite(tr.p_ned_m[:, 0])
    at_rest = ok & (tr.t_gps_s >= t_begin) & (tr.t_gps_s <= t_end)
    step = float(np.median(np.diff(tr.t_gps_s))) if tr.t_gps_s.size > 1 else 1.0
    if np.any(at_rest):
        best_q = tr.q[at_rest].min()
        sel = at_rest & (tr.q == best_q)
        sel &= tr.t_gps_s >= max(t_end - 60.0, tr.t_gps_s[sel].min())
        psi_ok = sel & np.isfinite(tr.psi_rad)
        if np.any(psi_ok):
            p = np.mean(tr.p_ned_m[sel, :2], axis=0)
            n_eff = _effective_n(int(np.count_nonzero(sel)), step)
            sd_p = float(np.sqrt(np.nanmean(tr.sd_n_m[sel] ** 2 + tr.sd_e_m[sel] ** 2) / 2
                                 / n_eff))
            sd_psi = float(np.sqrt(np.nanmean(tr.sd_psi_rad[psi_ok] ** 2) / n_eff))
            nav0 = np.array([p[0], p[1], 0.0, 0.0, _circmean(tr.psi_rad[psi_ok])])
            return Alignment(nav0, i0, np.array([sd_p, sd_p, 0.0, 0.0, sd_psi]),
                             f"rest phase, {int(np.count_nonzero(sel))} epochs of Q={best_q}")
    # no GPS at rest (or no baseline heading): start at the first epoch with a heading
    after = ok & np.isfinite(tr.psi_rad) & (tr.t_gps_s > t_end)
    if not np.any(after):
        raise ProcessingError("no GPS epoch with a heading after the rest phase: cannot align")
    k = int(np.argmax(after))
    i = int(np.searchsorted(pre.t_gps_s, tr.t_gps_s[k]))
    v = tr.v_ned_m_s[k, :2] if tr.v_ned_m_s is not None else np.zeros(2)
    v = np.where(np.isfinite(v), v, 0.0)
    dt = pre.t_gps_s[i] - tr.t_gps_s[k]
    p = tr.p_ned_m[k, :2] + v * dt
    sd_p = float(np.hypot(tr.sd_n_m[k], tr.sd_e_m[k]) / np.sqrt(2))
    sd_v = 2.0 * sd_p / step
    sd_psi = float(tr.sd_psi_rad[k]) if np.isfinite(tr.sd_psi_rad[k]) else 0.1
    return Alignment(np.array([p[0], p[1], v[0], v[1], tr.psi_rad[k]]), i,
                     np.array([sd_p, sd_p, sd_v, sd_v, sd_psi]),
                     "first GPS epoch with a heading after the rest phase")


def _reference(pre: Preprocessed, truth: Truth | None) -> tuple[str, FloatArray, FloatArray]:
    """Reference at every IMU sample: (kind, (n,4) north/east/v_n/v_e, (n,) psi)."""
    t = pre.t_gps_s
    if truth is not None:
        cols = [truth.north_m, truth.east_m, truth.v_north_m_s, truth.v_east_m_s]
        ref = np.column_stack([np.interp(t, truth.t_gps_s, c, left=np.nan, right=np.nan)
                               for c in cols])
        psi_t = np.unwrap(np.radians(truth.heading_deg))
        psi = np.interp(t, truth.t_gps_s, psi_t, left=np.nan, right=np.nan)
        return "truth", ref, psi
    if "carrier_phase" not in pre.tracks:
        return "none", np.full((t.size, 4), np.nan), np.full(t.size, np.nan)
    from scipy.interpolate import CubicSpline

    tr = pre.tracks["carrier_phase"]
    ref = np.full((t.size, 4), np.nan)
    psi = np.full(t.size, np.nan)
    good = np.isfinite(tr.p_ned_m[:, 0]) & (tr.q == 1)
    tt = tr.t_gps_s[good]
    if tt.size >= 4:
        # cubic spline per gap-free segment of fixed epochs (linear interpolation of 1 s
        # epochs cuts tight turns by decimetres)
        gaps = np.flatnonzero(np.diff(tt) > 1.5 * np.median(np.diff(tt))) + 1
        pn, pe = tr.p_ned_m[good, 0], tr.p_ned_m[good, 1]
        ps = np.unwrap(tr.psi_rad[good])
        for seg in np.split(np.arange(tt.size), gaps):
            if seg.size < 4:
                continue
            lo, hi = tt[seg[0]], tt[seg[-1]]
            m = (t >= lo) & (t <= hi)
            for j, y in enumerate((pn, pe)):
                cs = CubicSpline(tt[seg], y[seg])
                ref[m, j] = cs(t[m])
                ref[m, j + 2] = cs(t[m], 1)
            if np.all(np.isfinite(ps[seg])):
                psi[m] = CubicSpline(tt[seg], ps[seg])(t[m])
    return "carrier_phase", ref, psi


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


def _interval_means(f_b: FloatArray, omega: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Trapezoidal inputs: the value held over [k, k+1] is the mean of samples k and k+1.

    Holding sample k's rate over the interval delays the heading by half a sample in turns
    (20 ms at 25 Hz: about 0.3 deg RMS on the shared sample).
    """
    f2, w2 = f_b.copy(), omega.copy()
    if omega.size > 1:
        f2[:-1] = 0.5 * (f_b[:-1] + f_b[1:])
        w2[:-1] = 0.5 * (omega[:-1] + omega[1:])
    return f2, w2


def initial_covariance(cfg: FilterConfig, align: Alignment) -> FloatArray:
    """P0 diagonal (5,) of the nav error states: the configured sigmas, at least the
    alignment's own uncertainty when ``use_reported_sd``."""
    nz = cfg.noise
    return np.maximum(np.array([nz.p0_position_m, nz.p0_position_m, nz.p0_velocity_m_s,
                                nz.p0_velocity_m_s, nz.p0_heading_rad]),
                      np.nan_to_num(align.sd) if cfg.use_reported_sd else 0.0) ** 2


def lkf_qc(cfg: FilterConfig) -> FloatArray:
    """Continuous process noise diagonal (5,) of the paper's LKF (section V)."""
    nz = cfg.noise
    return np.array([nz.q_position_m, nz.q_position_m, nz.q_velocity_m_s,
                     nz.q_velocity_m_s, nz.q_heading_rad]) ** 2


def _withheld(pre: Preprocessed, cfg: FilterConfig, tr: GpsTrack,
              k_ep: npt.NDArray[np.int64], series: dict[str, FloatArray],
              start_t_gps_s: float) -> dict[str, Any]:
    """Errors at the carrier-phase epochs the filter did not use (``fusion.withheld``)."""
    ref_tr = pre.tracks["carrier_phase"]
    used = tr.t_gps_s[k_ep] if cfg.gps_solution == "carrier_phase" else np.zeros(0)
    out: dict[str, Any] = {}
    for est in ("fused", "forward"):
        if f"{est}_north_m" not in series:
            continue
        out[est] = withheld_errors(ref_tr, used, series["t_gps_s"], series[f"{est}_north_m"],
                                   series[f"{est}_east_m"], start_t_gps_s,
                                   ins_north_m=series["ins_north_m"],
                                   ins_east_m=series["ins_east_m"])
    return out


def effective_config(pre: Preprocessed, cfg: FilterConfig
                     ) -> tuple[FilterConfig, dict[str, Any]]:
    """The configuration the filter runs with: the augmented settings raised to the floors
    from the recording's rest phase (``fusion.models.rest_floors``) unless turned off.

    Returns it and {"floors", "basis", "raised"} ({} when nothing applies).
    """
    if cfg.model != "augmented" or not cfg.augmented.noise_floor_from_rest:
        return cfg, {}
    pc = pre.imu.report.get("pitch_compensation")
    tau = (float(pc["tau_s"]) if isinstance(pc, dict) and pc.get("method") == "attitude"
           else None)
    fl = rest_noise_floors(pre.imu.f_b_m_s2, np.radians(pre.imu.omega_b_deg_s), pre.t_gps_s,
                           pre.imu.rest.start_idx, pre.imu.rest.end_idx, tau)
    st, raised = apply_rest_floors(cfg.augmented, fl["floors"])
    return dataclasses.replace(cfg, augmented=st), {**fl, "raised": raised}


def _run_filter(cfg: FilterConfig, nav0: FloatArray, i0: int, f_b: FloatArray,
                omega: FloatArray, dt: FloatArray, P0: FloatArray, qc: FloatArray,
                idx: npt.NDArray[np.int64], shift: FloatArray, z: FloatArray,
                R: FloatArray) -> FilterOutput:
    """The chosen filter: the paper's 5-state LKF (section V) or the augmented model.

    ``f_b``/``omega`` are the inputs as the strapdown uses them (interval means when
    configured); smoothing (RTS) follows the forward pass when ``cfg.smoother``.
    """
    if cfg.model == "augmented":
        st = dataclasses.replace(cfg.augmented, smoother=cfg.smoother,
                                 interval_mean_inputs=False)
        ar = run_augmented(nav0, i0, f_b, omega, dt, P0, idx, shift, z, R, st)
        names = ("b_ax_m_s2", "b_ay_m_s2", "b_gz_deg_s", "s_gz", "s_ax")
        sens = ar.sensor_smoothed if ar.sensor_smoothed is not None else ar.sensor
        extra: dict[str, FloatArray] = {}
        for j in range(sens.shape[1]):
            col = sens[:, j] * (np.degrees(1.0) if j == 2 else 1.0)
            extra[f"est_{names[j]}"] = col
        return FilterOutput(
            nav=ar.nav, P_diag=ar.P_diag[:, :5], innov=ar.innov, S_diag=ar.S_diag, nis=ar.nis,
            nav_smoothed=ar.nav_smoothed,
            P_smoothed_diag=None if ar.P_smoothed_diag is None else ar.P_smoothed_diag[:, :5],
            extra_series=extra,
            extra_metrics={"pseudo_measurements": {"nhc": ar.n_nhc, "zupt": ar.n_zupt,
                                                   "zero_yaw_rate": ar.n_yaw_rate},
                           "bias_estimate_end": {
                               "b_ax_m_s2": float(sens[-1, 0]), "b_ay_m_s2": float(sens[-1, 1]),
                               "b_gz_deg_s": float(np.degrees(sens[-1, 2]))}},
        )
    res = run_lkf(nav0, i0, f_b, omega, dt, P0, qc, idx, shift, z, R,
                  closed_loop=(cfg.loop == "closed"), store_smoother=cfg.smoother)
    out = FilterOutput(nav=res.nav, P_diag=res.P_diag, innov=res.innov, S_diag=res.S_diag,
                       nis=res.nis, lkf=res)
    if cfg.smoother:
        sm = rts_smooth(res)
        out.nav_smoothed, out.P_smoothed_diag = sm.nav, sm.P_diag
        # the stored priors are large; keep the result light for callers
        res.P_prior = res.P_post = res.Phi = None
    return out


def solve(
    pre: Preprocessed,
    cfg: FilterConfig,
    truth: Truth | None = None,
    progress: Progress | None = None,
) -> Solution:
    """Run the paper's LKF (section V) on a preprocessed recording."""
    progress = progress or _noop
    if cfg.gps_solution not in pre.tracks:
        raise ProcessingError(
            f"the recording has no {cfg.gps_solution} solution (it has: "
            f"{', '.join(sorted(pre.tracks))})")
    tr = pre.tracks[cfg.gps_solution]
    t = pre.t_gps_s
    n = t.size
    progress("align", 0.05)
    align = _initial_state(pre, tr)
    nav0, i0 = align.nav0, align.start_idx
    dt = np.empty(n)
    dt[:-1] = np.diff(t)
    dt[-1] = dt[-2] if n > 1 else 0.0
    f_b = np.ascontiguousarray(pre.imu.f_b_m_s2[:, :2])
    omega = np.ascontiguousarray(pre.imu.omega_z_nav_rad_s)
    if cfg.interval_mean_inputs:
        f_b, omega = _interval_means(f_b, omega)

    # --- measurements: the schedule, outages, and the exact GPS time of each fix
    outages = outage_windows(float(t[0]), cfg)
    meas = build_measurements(t, tr, cfg, i0, outages)
    k_ep, idx, shift, z, R = meas.k_ep, meas.idx, meas.shift, meas.z, meas.R(cfg)
    P0, qc = initial_covariance(cfg, align), lkf_qc(cfg)
    progress("filter", 0.2)
    run_cfg, floors = effective_config(pre, cfg)
    out = _run_filter(run_cfg, nav0, i0, f_b, omega, dt, P0, qc, idx, shift, z, R)
    progress("ins", 0.7)
    ins = integrate(nav0, f_b, omega, dt, start=i0)

    progress("metrics", 0.8)
    ref_kind, ref, ref_psi = _reference(pre, truth)
    best = out.nav_smoothed if out.nav_smoothed is not None else out.nav
    best_P = out.P_smoothed_diag if out.P_smoothed_diag is not None else out.P_diag
    sd = np.sqrt(np.maximum(best_P, 0.0))
    series: dict[str, FloatArray] = {"t_gps_s": t}
    navs = [("ins", ins), ("fused", best)]
    if out.nav_smoothed is not None:
        navs.append(("forward", out.nav))
    for prefix, nav in navs:
        series[f"{prefix}_north_m"] = nav[:, 0]
        series[f"{prefix}_east_m"] = nav[:, 1]
        series[f"{prefix}_v_north_m_s"] = nav[:, 2]
        series[f"{prefix}_v_east_m_s"] = nav[:, 3]
        series[f"{prefix}_heading_deg"] = np.degrees(nav[:, 4]) % 360.0
    series["sd_north_m"] = sd[:, 0]
    series["sd_east_m"] = sd[:, 1]
    series["sd_v_north_m_s"] = sd[:, 2]
    series["sd_v_east_m_s"] = sd[:, 3]
    series["sd_heading_deg"] = np.degrees(sd[:, 4])
    if out.nav_smoothed is not None:
        sd_f = np.sqrt(np.maximum(out.P_diag, 0.0))
        series["forward_sd_north_m"] = sd_f[:, 0]
        series["forward_sd_east_m"] = sd_f[:, 1]
        series["forward_minus_smoothed_m"] = np.hypot(out.nav[:, 0] - best[:, 0],
                                                      out.nav[:, 1] - best[:, 1])
    for key, col in out.extra_series.items():
        series[key] = col
    series["ref_north_m"] = ref[:, 0]
    series["ref_east_m"] = ref[:, 1]
    series["ref_heading_deg"] = np.degrees(ref_psi) % 360.0
    series["err_north_m"] = best[:, 0] - ref[:, 0]
    series["err_east_m"] = best[:, 1] - ref[:, 1]
    series["err_horizontal_m"] = np.hypot(series["err_north_m"], series["err_east_m"])
    series["err_heading_deg"] = np.degrees(wrap_pi(best[:, 4] - ref_psi))

    used = np.zeros(tr.t_gps_s.size)
    used[k_ep] = 1.0
    gps: dict[str, FloatArray] = {
        "t_gps_s": tr.t_gps_s,
        "north_m": tr.p_ned_m[:, 0],
        "east_m": tr.p_ned_m[:, 1],
        "heading_deg": np.degrees(tr.psi_rad) % 360.0,
        "q": tr.q.astype(np.float64),
        "used": used,
    }
    nan_ep = np.full(tr.t_gps_s.size, np.nan)
    for key, ant in (("ant1", tr.ant1_ned_m), ("ant2", tr.ant2_ned_m)):
        gps[f"{key}_north_m"] = ant[:, 0] if ant is not None else nan_ep
        gps[f"{key}_east_m"] = ant[:, 1] if ant is not None else nan_ep
    gps["baseline_error_m"] = tr.baseline_error_m if tr.baseline_error_m is not None else nan_ep

    names = ("north_m", "east_m", "v_north_m_s", "v_east_m_s", "heading_deg")
    innov: dict[str, FloatArray] = {"t_gps_s": tr.t_gps_s[k_ep]}
    for j, nm in enumerate(names):
        scale = np.degrees(1.0) if j == 4 else 1.0
        innov[f"innov_{nm}"] = out.innov[:, j] * scale
        innov[f"sd_innov_{nm}"] = np.sqrt(out.S_diag[:, j]) * scale
    innov["nis"] = out.nis
    innov["dof"] = np.sum(np.isfinite(z), axis=1).astype(np.float64)

    speed_ref = np.hypot(ref[:, 2], ref[:, 3])
    driving = speed_ref > 1.0
    after = np.arange(n) >= i0
    # outages scored: the configured ones and the aiding solution's own gaps while filtering
    natural = [(a, b) for a, b in tr.outages() if b > t[i0] and a < t[-1]]
    scored = driving & after
    all_outages = outages + natural
    metrics = error_metrics(fused=best, ins=ins, ref=ref, ref_psi=ref_psi, mask=scored,
                            t_gps_s=t, outages=all_outages)
    for j, o in enumerate(metrics["outages"]):
        o["kind"] = "configured" if j < len(outages) else "gps_gap"
    if out.nav_smoothed is not None:
        metrics["estimate"] = "smoothed"
        metrics["forward"] = error_metrics(fused=out.nav, ins=ins, ref=ref, ref_psi=ref_psi,
                                           mask=scored, t_gps_s=t, outages=all_outages)
    else:
        metrics["estimate"] = "forward"
    err_ne = np.column_stack([series["err_north_m"], series["err_east_m"]])
    metrics["diagnostics"] = {
        "nis": nis_diagnostics(out.nis, innov["dof"]),
        "whiteness_north": whiteness(innov["innov_north_m"] / innov["sd_innov_north_m"]),
        "whiteness_east": whiteness(innov["innov_east_m"] / innov["sd_innov_east_m"]),
        "sigma_honesty": sigma_honesty(err_ne, sd[:, :2], scored),
        "reference": ref_kind,
    }
    metrics.update(out.extra_metrics)
    if floors:
        metrics["rest_floors"] = floors
    if ref_kind == "carrier_phase":
        metrics["withheld"] = _withheld(pre, cfg, tr, k_ep, series, float(t[i0]))
    metrics.update({
        "reference": ref_kind,
        "while_driving": True,
        "n_updates": int(k_ep.size),
        "filter_start_t_gps_s": float(t[i0]),
        "alignment": {"source": align.source, "heading_deg": float(np.degrees(nav0[4]) % 360),
                      "sd_heading_deg": float(np.degrees(align.sd[4])),
                      "sd_position_m": float(align.sd[0])},
        "gps_solution": cfg.gps_solution,
        "model": cfg.model,
        "nis_mean": float(np.nanmean(out.nis)) if np.any(np.isfinite(out.nis)) else None,
        "fusion_version": __version__,
    })
    if ref_kind == "carrier_phase":
        metrics["note"] = ("no truth: errors are against the carrier-phase DGPS solution, "
                           "which is also the aiding when gps_solution is carrier_phase")
    progress("done", 1.0)
    return Solution(config=cfg.to_dict(), series=series, gps=gps, innovations=innov,
                    metrics=metrics, lkf=out.lkf)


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
