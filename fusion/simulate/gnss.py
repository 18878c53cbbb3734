"""Simulated DGPS solutions of the two rover antennas at integer GPS seconds."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pymap3d

from fusion.simulate.params import SimParams
from fusion.simulate.sensors import gauss_markov, tilt_matrix
from fusion.simulate.trajectory import Trajectory

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


@dataclass(frozen=True)
class Solution:
    """One .pos file's content: epochs kept, geodetic positions, Q and written sd."""

    t_gps_s: FloatArray  # integer GPS seconds
    ned_m: FloatArray  # (m, 3) position with errors, local NED
    llh: FloatArray  # (m, 3) lat deg, lon deg, h m
    q: IntArray
    ns: IntArray
    sd_neu_m: FloatArray  # (m, 3)
    ratio: FloatArray
    mode: str  # "Kinematic" or "DGPS/DGNSS"


@dataclass(frozen=True)
class GnssTruth:
    t_gps_s: FloatArray  # epochs kept (after outages)
    antenna1_ned_m: FloatArray
    antenna2_ned_m: FloatArray
    centre_ned_m: FloatArray


def gps_epochs(
    p: SimParams, t0_gps_s: float, duration_s: float
) -> tuple[FloatArray, npt.NDArray[np.bool_]]:
    """Integer GPS seconds of the sessions and the mask of those outside the outages."""
    first = math.ceil(t0_gps_s + p.daq_lead_s - 1e-9)
    last = math.floor(t0_gps_s + duration_s - p.gps_lag_s + 1e-9)
    t = np.arange(first, last + 1, dtype=np.float64)
    keep = np.ones(len(t), dtype=bool)
    for start, end in p.outages:
        tau = t - t0_gps_s
        keep &= ~((tau >= start) & (tau <= end))
    return t, keep


def antenna_positions(
    traj: Trajectory, p: SimParams, tau_s: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """True NED positions of antenna 1, antenna 2 and their centre (the IMU), shape (m, 3)."""
    kin = traj.evaluate(tau_s)
    az = math.radians(p.antenna_1_to_2_azimuth_in_body_deg)
    half_b = 0.5 * p.baseline_m * np.array([math.cos(az), math.sin(az), 0.0])
    # body -> level: C_b^l = (C_l^b)^T; level -> n: rotation by psi about down.
    half_l = tilt_matrix(math.radians(p.tilt_roll_deg), math.radians(p.tilt_pitch_deg)).T @ half_b
    c, s = np.cos(kin.psi_rad), np.sin(kin.psi_rad)
    half_n = np.stack(
        [c * half_l[0] - s * half_l[1], s * half_l[0] + c * half_l[1], np.full_like(c, half_l[2])],
        axis=1,
    )
    centre = np.column_stack([kin.p_ne_m, np.full(len(tau_s), -p.rover_up_m)])
    return centre - half_n, centre + half_n, centre


def _ns_sequence(rng: np.random.Generator, m: int) -> IntArray:
    ns = np.empty(m, dtype=np.int64)
    value = int(rng.integers(6, 10))
    for i in range(m):
        if rng.random() < 0.01:
            value = int(np.clip(value + rng.choice([-1, 1]), 5, 10))
        ns[i] = value
    return ns


def _float_mask(p: SimParams, t: FloatArray, t0_gps_s: float) -> IntArray:
    """Float-session index per epoch (-1: fixed). Session 0 = the start; k = after outage k."""
    session = np.full(len(t), -1, dtype=np.int64)
    if len(t) == 0:
        return session
    session[t < t[0] + p.float_s - 1e-9] = 0
    if p.refloat_s > 0.0:
        for k, (_, end) in enumerate(p.outages, start=1):
            t_end = t0_gps_s + end
            session[(t > t_end) & (t <= t_end + p.refloat_s)] = k
    return session


def _to_llh(p: SimParams, ned: FloatArray) -> FloatArray:
    lat, lon, h = pymap3d.ned2geodetic(
        ned[:, 0], ned[:, 1], ned[:, 2], p.base_lat_deg, p.base_lon_deg, p.base_h_m
    )
    return np.column_stack([lat, lon, h])


def simulate_solutions(
    traj: Trajectory, p: SimParams, t0_gps_s: float, duration_s: float, rng: np.random.Generator
) -> tuple[GnssTruth, dict[tuple[str, int], Solution]]:
    """Carrier-phase ("cp") and pseudorange ("pr") solutions for antennas 1 and 2."""
    t_all, keep = gps_epochs(p, t0_gps_s, duration_s)
    t = t_all[keep]
    m = len(t_all)  # errors are drawn on all epochs, then the outages are cut out
    a1, a2, centre = antenna_positions(traj, p, t_all - t0_gps_s)
    truth = GnssTruth(t, a1[keep], a2[keep], centre[keep])
    session = _float_mask(p, t_all, t0_gps_s)
    vertical = np.array([1.0, 1.0, 2.0])
    out: dict[tuple[str, int], Solution] = {}
    for antenna, true_ned in ((1, a1), (2, a2)):
        ns = _ns_sequence(rng, m)
        # carrier phase: cm white noise when fixed; float: a 0.1-0.3 m offset that wanders
        err = rng.standard_normal((m, 3)) * p.cp_sd_m * vertical
        q = np.ones(m, dtype=np.int64)
        sd = np.tile(p.cp_sd_m * vertical, (m, 1))
        ratio = np.round(rng.uniform(4.0, 25.0, m), 1)
        for k in np.unique(session[session >= 0]):
            idx = np.flatnonzero(session == k)
            mag = rng.uniform(p.float_err_min_m, p.float_err_max_m, 3)
            offset = mag * rng.choice([-1.0, 1.0], 3) * vertical
            wander = np.cumsum(rng.standard_normal((len(idx), 3)) * 0.005, axis=0)
            err[idx] += offset + wander
            q[idx] = 2
            sd[idx] = p.float_sd_m * vertical
            ratio[idx] = np.round(rng.uniform(1.0, 2.9, len(idx)), 1)
        ned = (true_ned + err)[keep]
        out[("cp", antenna)] = Solution(
            t, ned, _to_llh(p, ned), q[keep], ns[keep], sd[keep], ratio[keep], "Kinematic"
        )
        # pseudorange: Gauss-Markov (time-correlated) + white, metres
        err_pr = np.zeros((m, 3))
        if m:
            gm = gauss_markov(rng, m, 1.0, p.pr_gm_sigma_m, p.pr_gm_tau_s, 3)
            err_pr = (gm + rng.standard_normal((m, 3)) * p.pr_white_m) * vertical
        ned_pr = (true_ned + err_pr)[keep]
        m_keep = len(t)
        out[("pr", antenna)] = Solution(
            t,
            ned_pr,
            _to_llh(p, ned_pr),
            np.full(m_keep, 4, dtype=np.int64),
            ns[keep],
            np.tile(p.pr_sd_m * vertical, (m_keep, 1)),
            np.zeros(m_keep),
            "DGPS/DGNSS",
        )
    return truth, out
