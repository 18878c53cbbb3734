"""fusion.gnss.track: local NED, two-antenna centre/heading/baseline, single antenna, velocities."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pymap3d
import pytest

from fusion.errors import ProcessingError
from fusion.gnss import track as gps

BASE = (48.1316, 11.5497, 567.0)


@dataclass
class Sol:
    t_gps_s: np.ndarray
    lat_deg: np.ndarray
    lon_deg: np.ndarray
    h_m: np.ndarray
    q: np.ndarray
    sd_n_m: np.ndarray
    sd_e_m: np.ndarray
    sd_u_m: np.ndarray
    v_n_m_s: np.ndarray | None = None
    v_e_m_s: np.ndarray | None = None
    v_u_m_s: np.ndarray | None = None


def _sol(t: np.ndarray, p_ned: np.ndarray, q: int = 1, sd: float = 0.01) -> Sol:
    lat, lon, h = pymap3d.ned2geodetic(p_ned[:, 0], p_ned[:, 1], p_ned[:, 2], *BASE)
    n = t.size
    return Sol(t, np.asarray(lat), np.asarray(lon), np.asarray(h), np.full(n, q),
               np.full(n, sd), np.full(n, sd), np.full(n, 2 * sd))


def _circle(t: np.ndarray, r: float = 8.0, v: float = 5.0) -> tuple[np.ndarray, np.ndarray]:
    """Position and heading on a circle driven clockwise (heading increases)."""
    w = v / r
    ang = w * t
    p = np.column_stack([r * np.sin(ang), r * (1 - np.cos(ang)), np.zeros_like(t)])
    psi = np.mod(ang, 2 * np.pi)  # direction of motion
    return p, psi


def test_to_local_ned_round_trip() -> None:
    p = np.array([[10.0, -20.0, 1.5], [0.0, 0.0, 0.0], [-300.0, 450.0, -12.0]])
    lat, lon, h = pymap3d.ned2geodetic(p[:, 0], p[:, 1], p[:, 2], *BASE)
    q = gps.to_local_ned(lat, lon, h, BASE)
    assert q.shape == (3, 3)
    np.testing.assert_allclose(q, p, atol=1e-6)
    one = gps.to_local_ned(BASE[0], BASE[1], BASE[2] + 2.0, BASE)
    np.testing.assert_allclose(one, [[0.0, 0.0, -2.0]], atol=1e-9)


@pytest.mark.parametrize("az_body_deg", [0.0, 90.0, -30.0])
def test_two_antenna_heading_and_centre_synthetic(az_body_deg: float) -> None:
    t = 1000.0 + np.arange(60.0)
    centre, psi = _circle(t - t[0])
    L = 1.4
    u_ang = psi + math.radians(az_body_deg)  # direction antenna 1 -> 2 in NED
    u = np.column_stack([np.cos(u_ang), np.sin(u_ang), np.zeros_like(t)])
    s1 = _sol(t, centre - 0.5 * L * u, q=1, sd=0.01)
    s2 = _sol(t, centre + 0.5 * L * u, q=2, sd=0.02)
    trk = gps.two_antenna_track(s1, s2, BASE, L, az_body_deg, velocity="none")
    np.testing.assert_allclose(trk.p_ned_m, centre, atol=1e-6)
    dpsi = np.angle(np.exp(1j * (trk.psi_rad - psi)))
    assert np.max(np.abs(dpsi)) < 1e-7
    assert np.all((trk.psi_rad >= 0) & (trk.psi_rad < 2 * np.pi))
    assert np.max(np.abs(trk.baseline_error_m)) < 1e-6
    assert np.all(trk.q == 2) and not trk.fixed.any()
    np.testing.assert_allclose(trk.sd_n_m, math.sqrt(0.01**2 + 0.02**2) / 2)
    # across the baseline: sqrt(0.01^2 + 0.02^2) / 1.4 whatever the azimuth (equal n/e sd)
    np.testing.assert_allclose(trk.sd_psi_rad, math.sqrt(0.01**2 + 0.02**2) / L)
    assert trk.v_ned_m_s is None


def test_two_antenna_join_and_outages() -> None:
    t = np.arange(100.0)
    centre = np.column_stack([t * 2.0, np.zeros_like(t), np.zeros_like(t)])
    u = np.array([[1.0, 0.0, 0.0]])
    keep1 = np.ones(t.size, bool)
    keep1[[5, 6]] = False  # antenna 1 misses 2 epochs
    keep2 = np.ones(t.size, bool)
    keep2[40:60] = False  # antenna 2: a 20 s outage
    t2 = t + 4e-4  # time tags within the 1 ms tolerance
    s1 = _sol(t[keep1], (centre - 0.7 * u)[keep1])
    s2 = _sol(t2[keep2], (centre + 0.7 * u)[keep2])
    trk = gps.two_antenna_track(s1, s2, BASE, 1.4, 0.0)
    assert trk.n_epochs == 100 - 2 - 20
    d = trk.to_dict()
    assert d["outages"] == [[4.0, 7.0], [39.0, 60.0]]
    assert d["epochs"] == 78 and d["n_fixed"] == 78
    json.dumps(d)
    # straight line at 2 m/s: every velocity estimate exact where defined
    v = trk.v_ned_m_s
    assert v is not None
    np.testing.assert_allclose(v[:, 0], 2.0, atol=1e-6)
    with pytest.raises(ProcessingError, match="no common epoch"):
        gps.two_antenna_track(s1, _sol(t + 0.5, centre), BASE, 1.4, 0.0)


def test_velocities_on_a_circle() -> None:
    """Closed form: on a circle the backward difference tagged at t_k is the chord velocity of
    [t_k - dt, t_k]: it points half an interval back and its error is about v w dt / 2."""
    dt, r, v0 = 1.0, 8.0, 5.0
    t = np.arange(0.0, 60.0, dt)
    p, _ = _circle(t, r, v0)
    w = v0 / r
    v_true = np.column_stack([v0 * np.cos(w * t), v0 * np.sin(w * t)])
    vb = gps.velocity_backward_difference(t, p[:, :2])
    vc = gps.velocity_central_difference(t, p[:, :2])
    vs = gps.velocity_spline(t, p[:, :2], smoothing=1e-12)
    assert np.all(np.isnan(vb[0])) and np.all(np.isnan(vc[[0, -1]]))
    eb = np.hypot(*(vb - v_true)[1:].T)
    ec = np.hypot(*(vc - v_true)[1:-1].T)
    es = np.hypot(*(vs - v_true)[5:-5].T)
    # the chord: |v| sin(w dt/2)/(w dt/2) rotated back by w dt / 2
    chord = 2 * v0 * np.sin(w * dt / 2) / (w * dt)
    expected_b = abs(chord * np.exp(-1j * w * dt / 2) - v0)
    np.testing.assert_allclose(eb, expected_b, rtol=1e-9)
    expected_c = v0 * (1 - np.sin(w * dt) / (w * dt))  # chord of [t-dt, t+dt], no rotation
    np.testing.assert_allclose(ec, expected_c, rtol=1e-6)
    assert eb.mean() > 1.5 and ec.mean() < 0.35 and es.max() < 0.05


def test_velocity_segments_split_at_gaps() -> None:
    t = np.concatenate([np.arange(10.0), 30 + np.arange(10.0)])
    p = np.where(t < 20, 1.0 * t, 100 - 3.0 * t)[:, None]
    for f in (gps.velocity_backward_difference, gps.velocity_central_difference,
              gps.velocity_spline):
        v = f(t, p)
        assert v.shape == (20, 1)
        fin = np.isfinite(v[:, 0])
        np.testing.assert_allclose(v[fin & (t < 20), 0], 1.0, atol=1e-6)
        np.testing.assert_allclose(v[fin & (t > 20), 0], -3.0, atol=1e-6)
    vb = gps.velocity_backward_difference(t, p)
    assert np.isnan(vb[10, 0])  # no difference across the gap


def test_single_antenna_heading() -> None:
    t = np.arange(0.0, 40.0)
    p, psi = _circle(t)
    p[:10] = p[10]  # parked for 10 s first
    sol = _sol(t, p)
    trk = gps.single_antenna_track(sol, BASE, min_speed_m_s=1.0)
    assert np.all(np.isnan(trk.psi_rad[:9]))
    mov = np.arange(t.size) >= 13
    d = np.angle(np.exp(1j * (trk.psi_rad[mov] - psi[mov])))[:-2]
    assert np.max(np.abs(np.rad2deg(d))) < 2.0
    # with the solution's own velocity columns the heading is theirs
    sol.v_n_m_s = np.full(t.size, 0.0)
    sol.v_e_m_s = np.full(t.size, -2.0)
    trk2 = gps.single_antenna_track(sol, BASE)
    np.testing.assert_allclose(trk2.psi_rad, 1.5 * np.pi)
    assert trk2.velocity_method == "solution" and trk2.ant2_ned_m is None


# --- the shared sample ----------------------------------------------------------------------


@pytest.fixture(scope="module")
def sample(sample_dir: Path) -> dict:
    from fusion.io.pos import read_pos
    from fusion.io.truth import read_truth_csv

    run = json.loads((sample_dir / "run.json").read_text())
    truth = read_truth_csv(sample_dir / "truth.csv")
    tracks = {}
    for kind, files in run["gps_files"].items():
        s1 = read_pos(sample_dir / files["antenna_1"])
        s2 = read_pos(sample_dir / files["antenna_2"])
        tracks[kind] = gps.two_antenna_track(s1, s2, run["base_llh"], run["antenna_baseline_m"],
                                             run["antenna_1_to_2_azimuth_in_body_deg"])
    return {"run": run, "truth": truth, "tracks": tracks}


def _truth_at(truth, t: np.ndarray) -> dict[str, np.ndarray]:
    psi = np.unwrap(np.deg2rad(truth.heading_deg))
    return {
        "n": np.interp(t, truth.t_gps_s, truth.north_m),
        "e": np.interp(t, truth.t_gps_s, truth.east_m),
        "vn": np.interp(t, truth.t_gps_s, truth.v_north_m_s),
        "ve": np.interp(t, truth.t_gps_s, truth.v_east_m_s),
        "psi": np.interp(t, truth.t_gps_s, psi),
    }


def test_sample_carrier_phase(sample: dict) -> None:
    trk = sample["tracks"]["carrier_phase"]
    tr = _truth_at(sample["truth"], trk.t_gps_s)
    fx = trk.fixed
    assert fx.sum() > 500 and (~fx).sum() > 0  # float initialisation phase present
    err = np.hypot(trk.p_ned_m[:, 0] - tr["n"], trk.p_ned_m[:, 1] - tr["e"])
    assert np.sqrt(np.mean(err[fx] ** 2)) < 0.02  # cm level (measured 5 mm)
    assert np.max(err[fx]) < 0.05
    # float epochs are decimetre-level: worse than fixed
    assert np.sqrt(np.mean(err[~fx] ** 2)) > 3 * np.sqrt(np.mean(err[fx] ** 2))
    d = trk.to_dict()
    assert d["baseline_error_fixed_rms_m"] < 0.01  # mm level (measured 7.4 mm)
    assert d["baseline_error_fixed_max_abs_m"] < 0.04
    dpsi = np.rad2deg(np.angle(np.exp(1j * (trk.psi_rad - tr["psi"]))))
    assert np.sqrt(np.mean(dpsi[fx] ** 2)) < 0.5  # well under 1 deg (measured 0.30)
    # the reported heading sd is consistent with the errors (within a factor 2)
    ratio = np.sqrt(np.mean(np.deg2rad(dpsi[fx]) ** 2)) / np.median(trk.sd_psi_rad[fx])
    assert 0.5 < ratio < 2.0


def test_sample_pseudorange_heading_unusable(sample: dict) -> None:
    """1.40 m between antennas with metre-level errors each: heading errors of tens of deg."""
    trk = sample["tracks"]["pseudorange"]
    tr = _truth_at(sample["truth"], trk.t_gps_s)
    dpsi = np.rad2deg(np.angle(np.exp(1j * (trk.psi_rad - tr["psi"]))))
    rms = np.sqrt(np.mean(dpsi**2))
    assert 30.0 < rms < 90.0  # measured 66 deg
    assert np.median(np.rad2deg(trk.sd_psi_rad)) > 20.0  # and the sd says so (46 deg)
    err = np.hypot(trk.p_ned_m[:, 0] - tr["n"], trk.p_ned_m[:, 1] - tr["e"])
    assert 0.2 < np.sqrt(np.mean(err**2)) < 2.0  # metre level (measured 0.69 m)


def test_sample_velocities_in_turns(sample: dict) -> None:
    trk = sample["tracks"]["carrier_phase"]
    tr = _truth_at(sample["truth"], trk.t_gps_s)
    omega = np.gradient(tr["psi"], trk.t_gps_s)
    turn = trk.fixed & (np.abs(omega) > 0.3)
    assert turn.sum() > 50
    p = trk.p_ned_m[:, :2]
    sd = np.hypot(trk.sd_n_m, trk.sd_e_m)
    rms = {}
    for name, v in {
        "backward": gps.velocity_backward_difference(trk.t_gps_s, p),
        "central": gps.velocity_central_difference(trk.t_gps_s, p),
        "spline": gps.velocity_spline(trk.t_gps_s, p, sd_m=sd),
    }.items():
        e = np.hypot(v[:, 0] - tr["vn"], v[:, 1] - tr["ve"])
        ok = turn & np.isfinite(e)
        rms[name] = float(np.sqrt(np.mean(e[ok] ** 2)))
    # measured: backward 1.29, central 0.34, spline 0.077 m/s RMS in turns
    assert rms["backward"] > 0.8
    assert rms["central"] < 0.5 * rms["backward"]
    assert rms["spline"] < 0.15 and rms["spline"] < 0.3 * rms["central"]
    # the track's own velocity is the spline's
    assert trk.v_ned_m_s is not None and trk.velocity_method == "spline"
