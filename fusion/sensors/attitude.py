"""Roll and pitch of a car from its three gyros, held to the road by GPS: level inputs for eq. (3).

The 2-D mechanisation of eq. (3) takes the body x/y specific force as the horizontal
acceleration. On a slope the x accelerometer also senses ``g sin(pitch)`` (0.17 m/s^2 per
degree) and the y accelerometer ``g sin(roll)``; a parking-garage ramp (5-10 deg over a few
seconds) or a car pitching on its suspension under braking puts metres per second into the
velocity between two 4 s fixes. A grade taken from GPS heights alone is too slow for that: it
sees only the mean slope between fixes.

``estimate_roll_pitch`` integrates the Euler-angle kinematics (z-y-x) of the body rates, so
that the fast part of roll and pitch comes from the gyros (including the yaw rate's share when
the car turns on a banked or sloped ramp), and pulls the slow part towards references with a
first-order complementary gain (time constant ``tau_s``):

* pitch towards the road grade from the GPS heights (``gps_grade_rad``) plus the IMU's pitch
  against the road (``estimate_pitch_offset``: an undeclared mounting pitch and the x
  accelerometer bias, which the grade cannot see) while moving;
* roll towards the accelerometer's gravity direction, with the centripetal acceleration
  ``v * omega_z`` taken out (``v`` the GPS speed; in turns the gyros carry the roll, since
  ``v`` between GPS epochs is a chord there), and both towards the accelerometer when the
  car stands (no acceleration to take out then).

It starts at the end of the rest phase from the tilt of the raw rest specific force.
``level_specific_force`` then rotates the raw body specific force into the levelled heading
frame: its x/y are horizontal accelerations plus the accelerometer biases (no gravity).

Forward only (causal in the IMU), apart from what the references carry: the grade and speed of
``fusion.sensors.slopes`` are central by default (they look ``every_s`` ahead); with its ``causal``
option they come from GPS epochs already received.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import NDArray

__all__ = ["RollPitch", "estimate_pitch_offset", "estimate_roll_pitch", "level_specific_force"]

FloatArray = NDArray[np.float64]
G_M_S2 = 9.80665
#: while moving the roll gain is divided by 1 + (omega_z / this)^2: the gyros carry turns
ROLL_HOLD_TURN_RATE_RAD_S = math.radians(10.0)


@dataclass(frozen=True)
class RollPitch:
    """Roll and pitch (rad) of the body at every IMU sample (held before ``start_idx``)."""

    roll_rad: FloatArray
    pitch_rad: FloatArray
    start_idx: int
    tau_s: float


@numba.njit(cache=True)
def _propagate(w, dt, start, phi0, th0, phi_ref, th_ref, k_phi, k_th):  # pragma: no cover
    n = w.shape[0]
    phi = np.full(n, np.nan)
    th = np.full(n, np.nan)
    p, q = phi0, th0
    for k in range(start, n):
        phi[k] = p
        th[k] = q
        wx, wy, wz = w[k, 0], w[k, 1], w[k, 2]
        sp, cp = np.sin(p), np.cos(p)
        tq = np.tan(q)
        dphi = wx + tq * (wy * sp + wz * cp)
        dth = wy * cp - wz * sp
        if k_phi[k] > 0.0:
            dphi += k_phi[k] * (phi_ref[k] - p)
        if k_th[k] > 0.0:
            dth += k_th[k] * (th_ref[k] - q)
        h = dt[k]
        p += dphi * h
        q += dth * h
    # before the start: hold the initial attitude (the vehicle stood)
    for k in range(start):
        phi[k] = phi0
        th[k] = th0
    return phi, th


def estimate_roll_pitch(
    f_b_m_s2: FloatArray, omega_b_rad_s: FloatArray, t_s: FloatArray, start_idx: int,
    rest_f_b_m_s2: FloatArray, grade_rad: FloatArray, speed_m_s: FloatArray,
    *, tau_s: float = 10.0, min_speed_m_s: float = 1.0, still_speed_m_s: float = 0.2,
    pitch_offset_rad: FloatArray | float = 0.0,
    roll_hold_turn_rate_rad_s: float = ROLL_HOLD_TURN_RATE_RAD_S,
) -> RollPitch:
    """Roll and pitch from the gyros, held to the grade and the accelerometer (module doc).

    ``f_b_m_s2``: raw body specific force (n,3), gravity included, no levelling;
    ``omega_b_rad_s``: body rates (n,3) with the turn-on biases removed;
    ``rest_f_b_m_s2``: the mean specific force at rest, for the initial tilt;
    ``grade_rad``: road grade at the IMU times (positive uphill);
    ``speed_m_s``: GPS horizontal speed at the IMU times (NaN where unknown);
    ``pitch_offset_rad``: the body's pitch against the road (``estimate_pitch_offset``; a
    scalar or one per sample): while moving the pitch is held to ``grade + pitch_offset``.
    With 0 the body is taken as parallel to the road, and an undeclared mounting pitch (or an
    x accelerometer bias, which the levelling cannot tell from one) stays in the levelled f_x
    as ``g sin(offset)``. ``roll_hold_turn_rate_rad_s`` (10 deg/s): while moving, the roll
    gain is divided by ``1 + (omega_z / this)^2``, so that in turns the gyros carry the roll
    and the centripetal term ``v omega_z``, with ``v`` interpolated between GPS epochs, does
    not pull it off.
    """
    f = np.asarray(f_b_m_s2, np.float64)
    w = np.ascontiguousarray(omega_b_rad_s, np.float64)
    t = np.asarray(t_s, np.float64)
    n = t.size
    dt = np.empty(n)
    dt[:-1] = np.diff(t)
    dt[-1] = dt[-2] if n > 1 else 0.0
    fr = np.asarray(rest_f_b_m_s2, np.float64)
    phi0 = float(np.arctan2(-fr[1], -fr[2]))
    th0 = float(np.arctan2(fr[0], np.hypot(fr[1], fr[2])))
    v = np.nan_to_num(np.asarray(speed_m_s, np.float64), nan=-1.0)
    gain = 1.0 / tau_s
    moving = v > min_speed_m_s
    still = (v >= 0.0) & (v < still_speed_m_s)
    # roll: gravity direction in the y-z plane after taking out the centripetal acceleration
    a_lat = np.where(v > 0.0, v, 0.0) * w[:, 2]
    phi_ref = np.arctan2(-(f[:, 1] - a_lat), -f[:, 2])
    th_acc = np.arctan2(f[:, 0], np.hypot(f[:, 1], f[:, 2]))
    road_ref = np.asarray(grade_rad, np.float64) + np.asarray(pitch_offset_rad, np.float64)
    th_ref = np.where(still, th_acc, road_ref)
    # in turns the centripetal term is only as good as the speed between GPS epochs (a chord
    # over 8 s of a 25 deg/s turn reads 26 % short: 3 deg of roll): the gyros carry the roll
    turn = w[:, 2] / roll_hold_turn_rate_rad_s
    k_phi = np.where(still, gain, np.where(moving, gain / (1.0 + turn * turn), 0.0))
    k_th = np.where(moving | still, gain, 0.0)
    phi, th = _propagate(w, dt, int(start_idx), phi0, th0, phi_ref, th_ref, k_phi, k_th)
    return RollPitch(roll_rad=phi, pitch_rad=th, start_idx=int(start_idx), tau_s=float(tau_s))


def estimate_pitch_offset(
    f_x_m_s2: FloatArray, t_s: FloatArray, start_idx: int, grade_rad: FloatArray,
    speed_m_s: FloatArray, offset0_rad: float, *, prior_s: float = 30.0,
) -> FloatArray:
    """The body's pitch against the road (rad) at every sample: a running mean, forward in time.

    An IMU mounted with a pitch ``mu`` against the car senses ``g sin(grade + mu)`` on x, and an
    x accelerometer bias ``b_x`` looks like ``mu = b_x / g``; neither is in the GPS grade, so a
    pitch held to the grade alone leaves ``g sin(mu) + b_x`` in the levelled f_x (0.1 m/s^2
    for 0.6 deg), which the rest levelling of the other modes removes. Along the road
    ``f_x = dv/dt + g sin(grade + offset)`` (v the speed along the road,
    ``v_horizontal / cos(grade)``; the suspension pitch is zero on average), so over the
    samples since ``start_idx`` where the speed is known

        offset_k = (prior_s g offset0 + sum_j (f_x - g sin(grade)) dt - (v_k - v_first))
                   / (prior_s g + g sum_j cos(grade) dt)

    The speed enters only as its change since the start: the error of a speed between GPS
    epochs does not add up, it is divided by the time driven. ``offset0_rad`` (the tilt at rest
    against the grade where the car drove off) weighs as ``prior_s`` seconds of driving; it is
    the estimate before the first known speed, and the last one is held where the speed is
    unknown again. ``f_x_m_s2``: the raw x specific force (gravity in, no levelling).
    """
    fx = np.asarray(f_x_m_s2, np.float64)
    t = np.asarray(t_s, np.float64)
    grade = np.asarray(grade_rad, np.float64)
    n = t.size
    out = np.full(n, float(offset0_rad))
    idx = np.arange(n)
    known = np.isfinite(np.asarray(speed_m_s, np.float64)) & (idx >= int(start_idx))
    if not np.any(known) or n < 2:
        return out
    v_along = np.where(known, np.nan_to_num(np.asarray(speed_m_s, np.float64)) / np.cos(grade),
                       0.0)
    dt = np.zeros(n)
    dt[:-1] = np.diff(t)
    # sample j's contribution covers [t_j, t_j+1]: the sums up to sample k use j < k
    w = np.where(known, dt, 0.0)
    num_c = np.concatenate([[0.0], np.cumsum((fx - G_M_S2 * np.sin(grade)) * w)[:-1]])
    den_c = np.concatenate([[0.0], np.cumsum(G_M_S2 * np.cos(grade) * w)[:-1]])
    first = int(np.argmax(known))
    k = idx[known]
    num = prior_s * G_M_S2 * offset0_rad + num_c[k] - (v_along[k] - v_along[first])
    den = prior_s * G_M_S2 + den_c[k]
    out[k] = np.where(den > 0.0, num / np.where(den > 0.0, den, 1.0), offset0_rad)
    # where the speed is unknown after the first known one: hold the last estimate
    last = np.maximum.accumulate(np.where(known, idx, -1))
    later = (last >= 0) & ~known
    out[later] = out[last[later]]
    return out


def level_specific_force(f_b_m_s2: FloatArray, att: RollPitch) -> FloatArray:
    """(n,2): the body specific force rotated into the levelled heading frame (x fwd, y right).

    ``f_h = R_y(theta) R_x(phi) f_b`` restricted to x/y; gravity (along the levelled z) drops
    out, so what is left is the horizontal acceleration plus the accelerometer biases.
    """
    f = np.asarray(f_b_m_s2, np.float64)
    sp, cp = np.sin(att.roll_rad), np.cos(att.roll_rad)
    st, ct = np.sin(att.pitch_rad), np.cos(att.pitch_rad)
    fx = ct * f[:, 0] + st * sp * f[:, 1] + st * cp * f[:, 2]
    fy = cp * f[:, 1] - sp * f[:, 2]
    return np.column_stack([fx, fy])

