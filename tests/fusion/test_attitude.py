"""fusion.sensors.attitude on analytic motions: tilt at rest, a ramp, a sloped spiral, a gyro bias.

The body specific force of a motion with roll phi, pitch theta (z-y-x Euler angles, heading
frame) and heading-frame acceleration a_h is ``f_b = R_x(phi)^T R_y(theta)^T (a_h - g)``; the
body rates follow from the Euler rates by the inverse kinematics.
"""

from __future__ import annotations

import numpy as np
import pytest

from fusion.sensors.attitude import estimate_roll_pitch, level_specific_force

G = 9.80665
RATE_HZ = 100.0


def _rx(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([o, z, z], -1), np.stack([z, c, -s], -1),
                     np.stack([z, s, c], -1)], -2)


def _ry(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([c, z, s], -1), np.stack([z, o, z], -1),
                     np.stack([-s, z, c], -1)], -2)


def _motion(t: np.ndarray, phi: np.ndarray, th: np.ndarray, psi_dot: np.ndarray,
            a_h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(f_b (n,3), omega_b (n,3)) for roll/pitch series, a yaw rate and a_h (n,3)."""
    dphi = np.gradient(phi, t)
    dth = np.gradient(th, t)
    w = np.column_stack([
        dphi - psi_dot * np.sin(th),
        dth * np.cos(phi) + psi_dot * np.sin(phi) * np.cos(th),
        -dth * np.sin(phi) + psi_dot * np.cos(phi) * np.cos(th),
    ])
    sf_h = a_h - np.array([0.0, 0.0, G])  # specific force in the heading frame (NED-like)
    r = np.einsum("nij,njk->nik", _ry(th), _rx(phi))  # body -> heading frame
    f_b = np.einsum("nji,nj->ni", r, sf_h)
    return f_b, w


def _t(duration_s: float) -> np.ndarray:
    return np.arange(0.0, duration_s, 1.0 / RATE_HZ)


def test_tilt_at_rest_levels_to_zero() -> None:
    t = _t(10.0)
    n = t.size
    phi, th = np.full(n, np.radians(3.0)), np.full(n, np.radians(-5.0))
    f_b, w = _motion(t, phi, th, np.zeros(n), np.zeros((n, 3)))
    att = estimate_roll_pitch(f_b, w, t, 0, f_b[0], np.zeros(n), np.zeros(n))
    assert np.allclose(att.roll_rad, phi, atol=1e-9)
    assert np.allclose(att.pitch_rad, th, atol=1e-9)
    assert np.abs(level_specific_force(f_b, att)).max() < 1e-9


def test_ramp_entry_is_followed_by_the_gyro() -> None:
    """A 9-deg ramp entered within 2 s while accelerating: the levelled f_x is the acceleration.

    The grade reference is deliberately slow (the mean over 8 s, as GPS heights 4 s apart give
    it): the gyro carries the entry, the reference only the slow part.
    """
    t = _t(30.0)
    n = t.size
    th = np.radians(-9.0) * np.clip((t - 10.0) / 2.0, 0.0, 1.0) ** 2 * (
        3 - 2 * np.clip((t - 10.0) / 2.0, 0.0, 1.0))
    a_x = 0.5 * np.sin(2 * np.pi * t / 15.0)
    a_h = np.column_stack([a_x, np.zeros(n), np.zeros(n)])
    f_b, w = _motion(t, np.zeros(n), th, np.zeros(n), a_h)
    kernel = np.ones(800) / 800
    slow_grade = np.convolve(np.pad(th, 400, mode="edge"), kernel, "same")[400:-400]
    att = estimate_roll_pitch(f_b, w, t, 0, f_b[0], slow_grade, np.full(n, 5.0), tau_s=10.0)
    f_h = level_specific_force(f_b, att)
    err = f_h[:, 0] - a_x
    naive = (f_b[:, 0] - f_b[0, 0]) - a_x  # rest-levelled f_x, no attitude
    assert np.abs(naive).max() > 1.4  # g sin(9 deg)
    assert np.sqrt(np.mean(err**2)) < 0.05
    assert np.abs(err).max() < 0.15
    assert np.abs(f_h[:, 1]).max() < 0.02


def test_sloped_spiral_needs_the_full_kinematics() -> None:
    """Turning at 25 deg/s down a 6-deg spiral ramp banked 3 deg: attitude stays put.

    The yaw rate shows up on the body y gyro (psi_dot sin(phi) cos(theta)): integrating the y
    gyro alone as pitch would drift 1.3 deg/s here.
    """
    t = _t(20.0)
    n = t.size
    phi, th = np.full(n, np.radians(3.0)), np.full(n, np.radians(-6.0))
    psi_dot = np.full(n, np.radians(25.0))
    v = 4.0
    a_h = np.column_stack([np.zeros(n), v * psi_dot, np.zeros(n)])  # centripetal, to the right
    f_b, w = _motion(t, phi, th, psi_dot, a_h)
    # no reference at all (speed unknown): the kinematics alone. The initial tilt comes from
    # the rest specific force; give the true attitude's to test the propagation itself
    fr = np.array([G * np.sin(th[0]), -G * np.sin(phi[0]) * np.cos(th[0]),
                   -G * np.cos(phi[0]) * np.cos(th[0])])
    att = estimate_roll_pitch(f_b, w, t, 0, fr, np.zeros(n), np.full(n, np.nan))
    assert np.degrees(np.abs(att.pitch_rad - th).max()) < 0.05
    assert np.degrees(np.abs(att.roll_rad - phi).max()) < 0.05
    naive_drift_deg = np.degrees(np.cumsum(w[:, 1]) / RATE_HZ)[-1]
    assert naive_drift_deg > 20.0
    f_h = level_specific_force(f_b, att)
    assert np.abs(f_h - a_h[:, :2]).max() < 0.02


@pytest.mark.parametrize("tau_s", [5.0, 10.0, 30.0])
def test_gyro_bias_is_held_by_the_references(tau_s: float) -> None:
    """A y gyro bias of 0.05 deg/s: held to about bias * tau by the grade; free, it drifts."""
    t = _t(200.0)
    n = t.size
    th = np.radians(2.0) * np.sin(2 * np.pi * t / 60.0)
    f_b, w = _motion(t, np.zeros(n), th, np.zeros(n), np.zeros((n, 3)))
    bias = np.radians(0.05)
    w_biased = w + np.array([0.0, bias, 0.0])
    held = estimate_roll_pitch(f_b, w_biased, t, 0, f_b[0], th, np.full(n, 8.0), tau_s=tau_s)
    free = estimate_roll_pitch(f_b, w_biased, t, 0, f_b[0], th, np.full(n, np.nan))
    late = t > 4 * tau_s
    err_held = np.degrees(np.abs(held.pitch_rad - th)[late]).max()
    assert err_held < 1.2 * 0.05 * tau_s
    assert np.degrees(abs(free.pitch_rad[-1] - th[-1])) > 8.0  # 0.05 deg/s * 200 s


def test_standing_still_uses_the_accelerometer() -> None:
    """Standing (speed 0) on a new tilt the gyro never saw: pulled to the accelerometer's."""
    t = _t(60.0)
    n = t.size
    phi, th = np.full(n, np.radians(2.0)), np.full(n, np.radians(-4.0))
    f_b, w = _motion(t, phi, th, np.zeros(n), np.zeros((n, 3)))
    att = estimate_roll_pitch(f_b, w, t, 0, np.array([0.0, 0.0, -G]), np.zeros(n),
                              np.zeros(n), tau_s=5.0)
    assert np.degrees(abs(att.pitch_rad[-1] - th[-1])) < 0.01
    assert np.degrees(abs(att.roll_rad[-1] - phi[-1])) < 0.01


def test_start_index_holds_the_initial_attitude_before_it() -> None:
    t = _t(5.0)
    n = t.size
    f_b, w = _motion(t, np.zeros(n), np.zeros(n), np.zeros(n), np.zeros((n, 3)))
    att = estimate_roll_pitch(f_b, w, t, 200, f_b[0], np.zeros(n), np.zeros(n))
    assert att.start_idx == 200
    assert np.all(np.isfinite(att.roll_rad)) and np.all(att.pitch_rad[:200] == att.pitch_rad[0])


def test_causal_grade_uses_only_received_epochs() -> None:
    """Changing the heights after time T leaves the causal grade before T as it was."""
    from fusion.gnss.track import GpsTrack
    from fusion.sensors.slopes import gps_grade_rad, thinned_speed_m_s

    t = np.arange(0.0, 120.0, 0.25)
    n = t.size
    down = -0.05 * 8.0 * t  # 5 % up at 8 m/s
    p = np.column_stack([8.0 * t, np.zeros(n), down])
    nan = np.full(n, np.nan)

    def track(pp: np.ndarray) -> GpsTrack:
        return GpsTrack(t_gps_s=t, p_ned_m=pp, psi_rad=np.zeros(n), ant1_ned_m=pp,
                        ant2_ned_m=None, baseline_length_m=None, baseline_error_m=None,
                        q=np.ones(n, np.int64), sd_n_m=nan, sd_e_m=nan, sd_psi_rad=nan,
                        fixed=np.ones(n, bool))

    t_imu = np.arange(0.0, 120.0, 0.01)
    g = gps_grade_rad(t_imu, track(p), 4.0, causal=True)
    assert np.allclose(g[t_imu > 4.0], np.arctan(0.05), atol=1e-9)
    p2 = p.copy()
    p2[t > 60.0, 2] += 3.0  # a step in height after 60 s
    g2 = gps_grade_rad(t_imu, track(p2), 4.0, causal=True)
    assert np.array_equal(g[t_imu < 60.0], g2[t_imu < 60.0])
    central = gps_grade_rad(t_imu, track(p2), 4.0)
    assert not np.allclose(central[(t_imu > 56.5) & (t_imu < 60.0)], np.arctan(0.05))
    sp = thinned_speed_m_s(t_imu, track(p), 4.0, causal=True)
    assert np.allclose(sp[(t_imu > 4.0) & (t_imu < 116.0)], 8.0)


def _stop_and_go_speed(t: np.ndarray) -> np.ndarray:
    """Speed along the road (m/s): off at 5 s, stops and goes (smooth steps)."""
    def step(t0: float, width: float) -> np.ndarray:
        x = np.clip((t - t0) / width, 0.0, 1.0)
        return x * x * (3 - 2 * x)
    return 8.0 * step(5.0, 6.0) - 6.0 * step(60.0, 4.0) + 7.0 * step(80.0, 5.0) \
        - 9.0 * step(150.0, 5.0) + 6.0 * step(170.0, 3.0)


def _gps_like(t: np.ndarray, x: np.ndarray, every_s: float = 4.0) -> np.ndarray:
    """x sampled every ``every_s`` and interpolated linearly, as the thinned GPS gives it."""
    tk = t[:: int(round(every_s * RATE_HZ))]
    return np.interp(t, tk, np.interp(tk, t, x))


@pytest.mark.parametrize("mu_deg", [-0.6, 3.0])
def test_pitch_offset_of_an_undeclared_tilt(mu_deg: float) -> None:
    """The IMU pitched ``mu`` against the car, over stops and goes and a 6 % hill: the running
    estimate forgets a wrong prior as ``prior_s / (prior_s + T)``; from the tilt at rest (the
    car stood level) it holds ``mu``, and the pitch held to grade + offset levels f_x where the
    pitch held to the grade alone leaves g sin(mu) in it."""
    from fusion.sensors.attitude import estimate_pitch_offset

    t = _t(240.0)
    n = t.size
    v_road = _stop_and_go_speed(t)
    a_road = np.gradient(v_road, t)
    grade = np.arctan(0.06) * np.clip((t - 100.0) / 20.0, 0.0, 1.0) * (t < 200.0)
    mu = np.radians(mu_deg)
    th = grade + mu
    a_h = np.column_stack([a_road * np.cos(grade), np.zeros(n), -a_road * np.sin(grade)])
    f_b, w = _motion(t, np.zeros(n), th, np.zeros(n), a_h)
    speed = _gps_like(t, v_road * np.cos(grade))  # horizontal, between epochs interpolated
    grade_gps = _gps_like(t, grade)
    wrong = estimate_pitch_offset(f_b[:, 0], t, 0, grade_gps, speed, 0.0, prior_s=30.0)
    assert wrong[0] == 0.0  # the prior before any driving
    late = t > 30.0
    bound = 30.0 / (30.0 + t[late]) * abs(mu) + np.radians(0.1)  # + the speed between epochs
    assert np.all(np.abs(wrong[late] - mu) < bound)
    off = estimate_pitch_offset(f_b[:, 0], t, 0, grade_gps, speed, float(th[0] - grade[0]),
                                prior_s=30.0)
    assert np.degrees(np.abs(off[late] - mu).max()) < 0.1
    assert np.degrees(np.abs(off - mu).max()) < 0.3  # moving off: the speed between epochs
    held = estimate_roll_pitch(f_b, w, t, 0, f_b[0], grade_gps, speed, pitch_offset_rad=off)
    grade_only = estimate_roll_pitch(f_b, w, t, 0, f_b[0], grade_gps, speed)
    err_held = level_specific_force(f_b, held)[late, 0] - a_road[late]
    err_grade = level_specific_force(f_b, grade_only)[late, 0] - a_road[late]
    assert abs(np.mean(err_grade)) > 0.8 * G * abs(np.sin(mu))  # g sin(mu) left in f_x
    assert abs(np.mean(err_held)) < 0.1 * G * abs(np.sin(mu))


def test_pitch_offset_holds_where_the_speed_is_unknown() -> None:
    from fusion.sensors.attitude import estimate_pitch_offset

    t = _t(60.0)
    n = t.size
    mu = np.radians(1.0)
    f_x = np.full(n, G * np.sin(mu))
    speed = np.full(n, 5.0)
    speed[t > 40.0] = np.nan  # the GPS track ends
    off = estimate_pitch_offset(f_x, t, 100, np.zeros(n), speed, 0.0, prior_s=10.0)
    assert np.all(off[:100] == 0.0)  # before the start: the prior
    assert np.all(np.diff(off[(t > 1.0) & (t <= 40.0)]) > 0.0)  # converging to mu
    assert np.all(off[t > 40.0] == off[t <= 40.0][-1])  # held


def test_roll_is_carried_by_the_gyros_in_a_turn() -> None:
    """A 25 deg/s turn at 5 m/s with the speed read 26 % short (the chord of 8 s of turn): the
    centripetal term the roll reference removes is 0.57 m/s^2 short. Held in turns by the
    gyros, the roll stays within 0.15 deg; pulled to the reference it goes off by 0.6 deg."""
    t = _t(40.0)
    n = t.size
    x = np.clip((t - 10.0) / 2.0, 0.0, 1.0)
    y = np.clip((t - 16.0) / 2.0, 0.0, 1.0)
    psi_dot = np.radians(25.0) * (x * x * (3 - 2 * x) - y * y * (3 - 2 * y))
    v = 5.0
    a_h = np.column_stack([np.zeros(n), v * psi_dot, np.zeros(n)])
    phi = np.full(n, np.radians(0.5))
    th = np.full(n, np.radians(-0.6))
    f_b, w = _motion(t, phi, th, psi_dot, a_h)
    speed = np.where(np.abs(psi_dot) > 0.0, 0.74 * v, v)
    held = estimate_roll_pitch(f_b, w, t, 0, f_b[0], np.zeros(n), speed, pitch_offset_rad=th)
    pulled = estimate_roll_pitch(f_b, w, t, 0, f_b[0], np.zeros(n), speed, pitch_offset_rad=th,
                                 roll_hold_turn_rate_rad_s=np.inf)
    print("roll error, held / pulled:", np.degrees(np.abs(held.roll_rad - phi).max()),
          np.degrees(np.abs(pulled.roll_rad - phi).max()))
    assert np.degrees(np.abs(held.roll_rad - phi).max()) < 0.15
    assert np.degrees(np.abs(pulled.roll_rad - phi).max()) > 0.6
