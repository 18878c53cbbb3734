"""simulate_run: one complete recording (run.json and the files it names) plus its truth."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from fusion.errors import ConfigError
from fusion.simulate import sensors
from fusion.simulate.gnss import GnssTruth, simulate_solutions
from fusion.simulate.params import SimParams
from fusion.simulate.trajectory import Trajectory
from fusion.simulate.writer import (
    DAQ_CHANNELS,
    write_daq,
    write_json,
    write_pos,
    write_truth_csv,
)
from fusion.timing.timebase import gps_minus_utc_s, t_gps_s_to_week_sow, utc_to_t_gps_s

FloatArray = npt.NDArray[np.float64]

FILE_NAMES = {
    "run": "run.json",
    "calibration": "calibration.json",
    "cp_1": "rover1_cp.pos",
    "cp_2": "rover2_cp.pos",
    "pr_1": "rover1_pr.pos",
    "pr_2": "rover2_pr.pos",
    "truth": "truth.csv",
    "truth_extra": "truth_extra.json",
}


@dataclass(frozen=True)
class SimTruth:
    """In-memory truth at every DAQ sample (what truth.csv holds, and more)."""

    t_gps_s: FloatArray  # true sample times
    p_ne_m: FloatArray  # (n, 2)
    v_ne_m_s: FloatArray  # (n, 2)
    a_ne_m_s2: FloatArray  # (n, 2)
    psi_rad: FloatArray  # unwrapped
    omega_z_rad_s: FloatArray  # d psi / dt
    f_b_m_s2: FloatArray  # (n, 3) true specific force (no sensor errors)
    omega_b_rad_s: FloatArray  # (n, 3) true inertial body rate (earth rate included)
    temperature_degC: FloatArray  # noqa: N815
    acc_bias_g: FloatArray  # (n, 3) in-run bias process added to f (in g)
    gyro_bias_deg_s: FloatArray  # (n, 3) in-run bias process added to w (deg/s)
    volts: FloatArray  # (n, 8) the DAQ channels as written (quantised)
    gnss: GnssTruth


@dataclass(frozen=True)
class SimResult:
    out_dir: Path
    run_json: Path
    files: dict[str, Path]  # role -> path (run, calibration, daq, cp_1, cp_2, pr_1, pr_2, ...)
    params: SimParams
    t0_gps_s: float  # GPS time of the DAQ's first sample
    duration_s: float
    n_samples: int
    sample_rate_true_hz: float
    gps_minus_utc_s: int
    marker_utc: datetime
    marker_start_t_gps_s: float
    motion_start_t_gps_s: float
    motion_end_t_gps_s: float
    distance_m: float
    laps: float
    n_gps_epochs: int
    pps_t_gps_s: FloatArray  # PPS pulses present in the channel (after missing ones)
    missing_pps_t_gps_s: FloatArray
    swallowed_pps_t_gps_s: FloatArray  # PPS pulses overlapped by the marker
    sensor_truth: dict[str, Any]
    calibration_file: dict[str, Any]
    truth: SimTruth = field(repr=False)

    def summary(self) -> dict[str, Any]:
        return {
            "out_dir": str(self.out_dir),
            "files": {k: v.name for k, v in self.files.items()},
            "t0_gps_s": self.t0_gps_s,
            "duration_s": self.duration_s,
            "n_samples": self.n_samples,
            "gps_minus_utc_s": self.gps_minus_utc_s,
            "marker_utc": self.marker_utc.isoformat().replace("+00:00", "Z"),
            "n_gps_epochs": self.n_gps_epochs,
            "distance_m": self.distance_m,
            "laps": self.laps,
        }


def _marker(p: SimParams, start_utc: datetime) -> tuple[datetime, float, float]:
    """marker_utc (whole second), its GPS start time, and the delay used."""
    t = start_utc + timedelta(seconds=p.marker_after_s)
    marker_utc = t.replace(microsecond=0)
    marker_gps = utc_to_t_gps_s(marker_utc)
    delay = p.marker_delay_s
    overlaps = delay < p.pps_width_s or delay + p.marker_width_s > 1.0
    if p.marker_swallows_pps and not overlaps:
        delay = 0.65  # the marker's 0.5 s then covers the next second's PPS pulse
    return marker_utc, marker_gps + delay, delay


@dataclass(frozen=True)
class TimeReference:
    """The simulated time-reference channel (before quantisation) and its truth."""

    volts: FloatArray  # with noise, not quantised
    marker_utc: datetime
    marker_gps: float
    marker_delay: float
    pps: FloatArray  # GPS times of the PPS pulses present (after missing ones)
    missing: FloatArray
    swallowed: FloatArray


def _time_reference(p: SimParams, start_utc: datetime, t0_gps: float, duration: float,
                    tau: FloatArray, rng_tref: np.random.Generator) -> TimeReference:
    """PPS OR marker, through the analog edges, plus noise (``rng_tref`` as simulate_run's)."""
    n = tau.size
    marker_utc, marker_gps, marker_delay = _marker(p, start_utc)
    marker_tau = marker_gps - t0_gps
    if not 0.0 <= marker_tau <= duration - p.marker_width_s:
        raise ConfigError(
            "marker_after_s", f"the marker at {marker_tau:.2f} s is outside the DAQ's {duration} s"
        )
    pps = np.arange(math.floor(t0_gps) - 1, math.floor(t0_gps + duration) + 1, dtype=np.float64)
    swallowed = pps[(pps < marker_gps + p.marker_width_s) & (pps + p.pps_width_s > marker_gps)]
    candidates = pps[
        (pps > t0_gps + 5.0) & (pps < t0_gps + duration - 5.0) & (np.abs(pps - marker_gps) > 3.0)
    ]
    if p.missing_pps > len(candidates):
        raise ConfigError("missing_pps", f"{p.missing_pps} > {len(candidates)} droppable pulses")
    missing = np.sort(rng_tref.choice(candidates, p.missing_pps, replace=False))
    if p.pps_gaps:
        rel = pps - t0_gps
        in_gap = np.zeros(pps.size, dtype=bool)
        for g0, g1 in p.pps_gaps:
            in_gap |= (rel >= g0) & (rel < g1)
        missing = np.union1d(missing, pps[in_gap & ~np.isin(pps, swallowed)])
    pps = pps[~np.isin(pps, missing)]
    on = np.concatenate([pps, [marker_gps]]) - t0_gps
    off = np.concatenate([pps + p.pps_width_s, [marker_gps + p.marker_width_s]]) - t0_gps
    m_on, m_off = sensors.merge_pulses(on, off)
    u_tref = sensors.time_reference_volts(tau, m_on, m_off, p.timeref_high_V, p.timeref_tau_s,
                                          fall_tau_s=p.timeref_fall_tau_s)
    u_tref = u_tref + rng_tref.normal(0.0, p.timeref_noise_V, n)
    return TimeReference(u_tref, marker_utc, marker_gps, marker_delay, pps, missing, swallowed)


@dataclass(frozen=True)
class TimeReferenceRun:
    """``simulate_time_reference``: the quantised channel of a run and its timing truth."""

    volts: FloatArray  # the time_reference column as simulate_run writes it
    sample_rate_hz: float  # nominal
    t0_gps_s: float
    clock_ppm: float
    marker_utc: datetime
    marker_start_t_gps_s: float
    pps_t_gps_s: FloatArray
    missing_pps_t_gps_s: FloatArray
    swallowed_pps_t_gps_s: FloatArray


def simulate_time_reference(params: SimParams | None = None) -> TimeReferenceRun:
    """The time-reference channel of ``simulate_run(dir, params)`` alone (same samples, same
    noise), without the inertial sensors, GPS and files: for sweeps of the time sync."""
    p = params if params is not None else SimParams()
    p.validate()
    start_utc = p.start_utc_aware()
    t0_gps = utc_to_t_gps_s(start_utc)
    streams = np.random.SeedSequence(p.seed).spawn(6)
    rng_tref = np.random.default_rng(streams[3])
    duration = Trajectory.from_params(p).profile.duration_s
    rate_true = p.sample_rate_hz * (1.0 + p.clock_ppm * 1e-6)
    n = int(math.floor(duration * rate_true + 1e-9)) + 1
    tau = np.arange(n, dtype=np.float64) / rate_true
    tref = _time_reference(p, start_utc, t0_gps, duration, tau, rng_tref)
    return TimeReferenceRun(
        volts=sensors.quantise_V(tref.volts),
        sample_rate_hz=p.sample_rate_hz,
        t0_gps_s=t0_gps,
        clock_ppm=p.clock_ppm,
        marker_utc=tref.marker_utc,
        marker_start_t_gps_s=tref.marker_gps,
        pps_t_gps_s=tref.pps,
        missing_pps_t_gps_s=tref.missing,
        swallowed_pps_t_gps_s=tref.swallowed,
    )


def simulate_run(out_dir: Path, params: SimParams | None = None) -> SimResult:
    """Write a complete recording into ``out_dir`` (created if needed) and return its truth."""
    p = params if params is not None else SimParams()
    p.validate()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)

    start_utc = p.start_utc_aware()
    leap = gps_minus_utc_s(start_utc)
    t0_gps = utc_to_t_gps_s(start_utc)
    streams = np.random.SeedSequence(p.seed).spawn(6)
    rng_coef, rng_imu, rng_temp, rng_tref, rng_gnss, _ = (np.random.default_rng(s) for s in streams)

    traj = Trajectory.from_params(p)
    duration = traj.profile.duration_s
    if gps_minus_utc_s(start_utc + timedelta(seconds=duration)) != leap:
        raise ConfigError("start_utc", "the run spans a leap second; start it after the step")
    rate_true = p.sample_rate_hz * (1.0 + p.clock_ppm * 1e-6)
    n = int(math.floor(duration * rate_true + 1e-9)) + 1
    tau = np.arange(n, dtype=np.float64) / rate_true  # true time since the first sample
    dt = 1.0 / rate_true
    kin = traj.evaluate(tau)
    f_b, omega_b = sensors.true_inertial(kin, p)

    # --- inertial sensors (eq. (1)) ------------------------------------------------------
    coeffs = sensors.SensorCoefficients.draw(rng_coef, p)
    temp = sensors.temperature_degC(rng_temp, tau, p)
    acc_bias_g = sensors.gauss_markov(rng_imu, n, dt, p.acc_bias_sigma_g, p.acc_bias_tau_s, 3)
    gyro_bias = sensors.gauss_markov(rng_imu, n, dt, p.gyro_bias_sigma_deg_s, p.gyro_bias_tau_s, 3)
    f_meas_g = f_b / p.g_m_s2 + acc_bias_g + rng_imu.standard_normal((n, 3)) * p.acc_noise_g
    w_meas = np.degrees(omega_b) + gyro_bias + rng_imu.standard_normal((n, 3)) * p.gyro_noise_deg_s
    u_acc = sensors.accelerometer_volts(f_meas_g, tau, temp, coeffs.truth["accelerometer"])
    u_gyro = sensors.gyroscope_volts(w_meas, temp, coeffs.truth["gyroscope"])
    tcal = coeffs.truth["temperature"]
    u_temp = temp / tcal["scale_degC_per_V"] + tcal["offset_V"] + rng_imu.normal(0.0, 7e-4, n)

    # --- time reference: PPS OR marker -----------------------------------------------------
    tref = _time_reference(p, start_utc, t0_gps, duration, tau, rng_tref)
    marker_utc, marker_gps, marker_delay = tref.marker_utc, tref.marker_gps, tref.marker_delay
    pps, missing, swallowed, u_tref = tref.pps, tref.missing, tref.swallowed, tref.volts

    volts = sensors.quantise_V(np.column_stack([u_acc, u_gyro, u_temp, u_tref]))

    # --- GPS -------------------------------------------------------------------------------
    gnss_truth, solutions = simulate_solutions(traj, p, t0_gps, duration, rng_gnss)

    # --- files -------------------------------------------------------------------------------
    files = {role: out_dir / name for role, name in FILE_NAMES.items()}
    daq_name = "daq.txt" if p.encoding == "text" else "daq.bin"
    files["daq"] = out_dir / daq_name
    write_daq(files["daq"], volts, p.encoding)
    base_llh = (p.base_lat_deg, p.base_lon_deg, p.base_h_m)
    for kind in ("cp", "pr"):
        for antenna in (1, 2):
            write_pos(files[f"{kind}_{antenna}"], solutions[(kind, antenna)], base_llh)
    write_json(files["calibration"], coeffs.calibration_file)
    run_doc = {
        "format": "field-run/1",
        "sample_rate_hz": p.sample_rate_hz,
        "daq_file": daq_name,
        "daq_encoding": p.encoding,
        "calibration_file": FILE_NAMES["calibration"],
        "gps_files": {
            "carrier_phase": {"antenna_1": FILE_NAMES["cp_1"], "antenna_2": FILE_NAMES["cp_2"]},
            "pseudorange": {"antenna_1": FILE_NAMES["pr_1"], "antenna_2": FILE_NAMES["pr_2"]},
        },
        "daq_channels": list(DAQ_CHANNELS),
        "marker_utc": marker_utc.astimezone(UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "base_llh": list(base_llh),
        "antenna_baseline_m": p.baseline_m,
        "antenna_1_to_2_azimuth_in_body_deg": p.antenna_1_to_2_azimuth_in_body_deg,
        "imu_at_baseline_centre": True,
    }
    write_json(files["run"], run_doc)

    t_gps = t0_gps + tau
    write_truth_csv(files["truth"], t_gps, kin.p_ne_m, kin.v_ne_m_s, kin.psi_rad)

    rest = tau < p.rest0_s
    sensor_truth: dict[str, Any] = {
        "accelerometer": {
            a: {
                **coeffs.truth["accelerometer"][a],
                "bias_g_mean": float(acc_bias_g[:, i].mean()),
                "bias_g_rest0_mean": float(acc_bias_g[rest, i].mean()) if rest.any() else None,
                "noise_g": p.acc_noise_g,
            }
            for i, a in enumerate(sensors.AXES)
        },
        "gyroscope": {
            a: {
                **coeffs.truth["gyroscope"][a],
                "bias_deg_s_mean": float(gyro_bias[:, i].mean()),
                "bias_deg_s_rest0_mean": float(gyro_bias[rest, i].mean())
                if rest.any() else None,
                "noise_deg_s": p.gyro_noise_deg_s,
            }
            for i, a in enumerate(sensors.AXES)
        },
        "temperature": {
            **tcal,
            "start_degC": float(temp[0]),
            "end_degC": float(temp[-1]),
        },
        "note": (
            "u follows eq. (1) with these coefficients, applied to f_true + bias(t) + noise "
            "(accelerometers, g) and w_true + bias(t) + noise (gyros, deg/s); bias(t) is a "
            "Gauss-Markov process whose means are given; gyros include the earth rate"
        ),
    }

    def sow(t: float) -> float:
        return float(t_gps_s_to_week_sow(t)[1])

    week0, sow0 = t_gps_s_to_week_sow(t0_gps)
    extra = {
        "daq_first_sample_gps_week": int(week0),
        "daq_first_sample_gps_sow": float(sow0),
        "daq_clock_ppm": p.clock_ppm,
        "daq_sample_rate_true_hz": rate_true,
        "daq_samples": n,
        "gps_minus_utc_s": leap,
        "marker_utc": run_doc["marker_utc"],
        "marker_start_gps_week": int(t_gps_s_to_week_sow(marker_gps)[0]),
        "marker_start_gps_sow": sow(marker_gps),
        "marker_delay_s": marker_delay,
        "pps_missing_gps_sow": [sow(t) for t in missing],
        "pps_swallowed_gps_sow": [sow(t) for t in swallowed],
        "motion_start_gps_sow": sow(t0_gps + traj.profile.motion_start_s),
        "motion_end_gps_sow": sow(t0_gps + traj.profile.motion_end_s),
        "gps_first_epoch_gps_sow": sow(gnss_truth.t_gps_s[0]) if len(gnss_truth.t_gps_s) else None,
        "gps_last_epoch_gps_sow": sow(gnss_truth.t_gps_s[-1]) if len(gnss_truth.t_gps_s) else None,
        "distance_m": traj.profile.distance_m,
        "laps": traj.profile.distance_m / traj.circuit.perimeter_m,
        "circuit_perimeter_m": traj.circuit.perimeter_m,
        "rover_up_m": p.rover_up_m,
        "earth_rate_included": p.earth_rate,
        "coriolis_included": p.coriolis,
        "sensor_truth": sensor_truth,
        "scenario": "fusion.simulate",
        "seed": p.seed,
        "params": p.to_json_dict(),
    }
    write_json(files["truth_extra"], extra)

    truth = SimTruth(
        t_gps_s=t_gps,
        p_ne_m=kin.p_ne_m,
        v_ne_m_s=kin.v_ne_m_s,
        a_ne_m_s2=kin.a_ne_m_s2,
        psi_rad=kin.psi_rad,
        omega_z_rad_s=kin.omega_z_rad_s,
        f_b_m_s2=f_b,
        omega_b_rad_s=omega_b,
        temperature_degC=temp,
        acc_bias_g=acc_bias_g,
        gyro_bias_deg_s=gyro_bias,
        volts=volts,
        gnss=gnss_truth,
    )
    return SimResult(
        out_dir=out_dir,
        run_json=files["run"],
        files=files,
        params=p,
        t0_gps_s=t0_gps,
        duration_s=duration,
        n_samples=n,
        sample_rate_true_hz=rate_true,
        gps_minus_utc_s=leap,
        marker_utc=marker_utc,
        marker_start_t_gps_s=marker_gps,
        motion_start_t_gps_s=t0_gps + traj.profile.motion_start_s,
        motion_end_t_gps_s=t0_gps + traj.profile.motion_end_s,
        distance_m=traj.profile.distance_m,
        laps=traj.profile.distance_m / traj.circuit.perimeter_m,
        n_gps_epochs=len(gnss_truth.t_gps_s),
        pps_t_gps_s=pps,
        missing_pps_t_gps_s=missing,
        swallowed_pps_t_gps_s=swallowed,
        sensor_truth=sensor_truth,
        calibration_file=coeffs.calibration_file,
        truth=truth,
    )
