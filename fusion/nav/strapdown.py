"""2-D strapdown mechanisation of the paper's section III (eq. 3, Fig. 6).

State ``nav = [p_n_m, p_e_m, v_n_m_s, v_e_m_s, psi_rad]`` in the local NED frame ``n``
(``fusion`` contract: heading ``psi`` rotates n to b about down, 0 = north, pi/2 = east).

Inputs per IMU sample ``k``: the horizontal body specific force ``f_b_m_s2[k] = (f_x, f_y)``
(x forward, y right; already levelled and gravity-compensated by calibration, i.e. the
``C_n^b g^n`` term of eq. (3) has been removed), the yaw rate ``omega_z_rad_s[k]`` and
``dt_s[k] = t[k+1] - t[k]`` (the last element is unused).

Nav-frame form of eq. (3)
-------------------------
Eq. (3) writes the body-frame acceleration as ``a^b = f - omega x v^b`` (gravity removed):
the velocity is integrated in the body frame with the centripetal term, then rotated to n.
With ``v^n = C_b^n v^b`` and ``dC_b^n/dt = C_b^n [omega x]``,

    dv^n/dt = C_b^n (dv^b/dt + omega x v^b) = C_b^n (f - omega x v^b + omega x v^b) = C_b^n f,

so integrating the rotated specific force ``C_b^n(psi) f`` in n is the same motion as integrating
eq. (3)'s ``a^b`` in b and rotating the result: the centripetal term cancels exactly. The
nav-frame form needs no body velocity and is what ``mechanise_step`` does, with the rotation
(eq. 14) evaluated at the mid-interval heading and trapezoidal position integration (both
second order). ``body_acceleration`` gives eq. (3)'s ``a^b`` for display.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

__all__ = ["NAV_FIELDS", "body_acceleration", "integrate", "mechanise_step"]

#: names of the nav-state components, in order
NAV_FIELDS = ("p_n_m", "p_e_m", "v_n_m_s", "v_e_m_s", "psi_rad")


@njit(cache=True)
def mechanise_step(nav: NDArray[np.float64], f_x: float, f_y: float, omega_z: float,
                   dt: float) -> None:
    """Advance ``nav`` (float64[5], in place) by one IMU interval ``dt`` (Fig. 6).

    ``f_x``, ``f_y``: body specific force (m/s^2) held over the interval; ``omega_z``: yaw
    rate (rad/s) held over the interval.
    """
    psi = nav[4]
    psi_mid = psi + 0.5 * omega_z * dt
    c = math.cos(psi_mid)
    s = math.sin(psi_mid)
    # eq. (14): C_b^n(psi) f^b, at the mid-interval heading
    f_n = c * f_x - s * f_y
    f_e = s * f_x + c * f_y
    v_n_new = nav[2] + f_n * dt
    v_e_new = nav[3] + f_e * dt
    # trapezoidal position (eq. 12: s' = v)
    nav[0] += 0.5 * (nav[2] + v_n_new) * dt
    nav[1] += 0.5 * (nav[3] + v_e_new) * dt
    nav[2] = v_n_new
    nav[3] = v_e_new
    # eq. (15): E = 1 in 2-D, psi' = omega_z
    nav[4] = psi + omega_z * dt


@njit(cache=True)
def _integrate_core(nav0: NDArray[np.float64], f_b: NDArray[np.float64],
                    omega_z: NDArray[np.float64], dt: NDArray[np.float64],
                    start: int, out: NDArray[np.float64]) -> None:
    n = out.shape[0]
    nav = nav0.copy()
    for k in range(min(start + 1, n)):
        for i in range(5):
            out[k, i] = nav[i]
    for k in range(start, n - 1):
        mechanise_step(nav, f_b[k, 0], f_b[k, 1], omega_z[k], dt[k])
        for i in range(5):
            out[k + 1, i] = nav[i]


def _as_inputs(f_b_m_s2: NDArray, omega_z_rad_s: NDArray, dt_s: NDArray
               ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    f_b = np.ascontiguousarray(f_b_m_s2, dtype=np.float64)
    omega = np.ascontiguousarray(omega_z_rad_s, dtype=np.float64)
    dt = np.ascontiguousarray(dt_s, dtype=np.float64)
    n = omega.shape[0]
    if f_b.ndim != 2 or f_b.shape != (n, 2):
        raise ValueError(f"f_b_m_s2 must have shape (n, 2) = ({n}, 2), got {f_b.shape}")
    if omega.ndim != 1:
        raise ValueError(f"omega_z_rad_s must be 1-D, got shape {omega.shape}")
    if dt.shape != (n,):
        raise ValueError(f"dt_s must have shape ({n},), got {dt.shape}")
    return f_b, omega, dt


def integrate(nav0: NDArray, f_b_m_s2: NDArray, omega_z_rad_s: NDArray, dt_s: NDArray,
              start: int = 0) -> NDArray[np.float64]:
    """Run the mechanisation from sample ``start``; returns nav (n, 5), row k at sample k.

    Rows ``0..start`` equal ``nav0`` (vehicle at rest before ``start``); row ``k+1`` is row
    ``k`` advanced with ``f_b_m_s2[k]``, ``omega_z_rad_s[k]`` and ``dt_s[k]``.
    """
    f_b, omega, dt = _as_inputs(f_b_m_s2, omega_z_rad_s, dt_s)
    nav0_a = np.ascontiguousarray(nav0, dtype=np.float64)
    if nav0_a.shape != (5,):
        raise ValueError(f"nav0 must have shape (5,), got {nav0_a.shape}")
    n = omega.shape[0]
    if not 0 <= start < max(n, 1):
        raise ValueError(f"start={start} outside 0..{n - 1}")
    out = np.empty((n, 5), dtype=np.float64)
    _integrate_core(nav0_a, f_b, omega, dt, int(start), out)
    return out


def body_acceleration(f_b_m_s2: NDArray, omega_z_rad_s: NDArray,
                      v_b_m_s: NDArray) -> NDArray[np.float64]:
    """Eq. (3) without gravity: ``a^b = f - omega x v^b`` for the horizontal components.

    With ``omega = (0, 0, omega_z)`` (z down) and ``v^b = (v_x, v_y, 0)``,
    ``omega x v^b = (-omega_z v_y, omega_z v_x, 0)``, so
    ``a_x = f_x + omega_z v_y`` and ``a_y = f_y - omega_z v_x``. Shapes: (n, 2), (n,), (n, 2)
    (or broadcastable); returns (n, 2) in m/s^2.
    """
    f_b = np.asarray(f_b_m_s2, dtype=np.float64)
    w = np.asarray(omega_z_rad_s, dtype=np.float64)
    v_b = np.asarray(v_b_m_s, dtype=np.float64)
    a_b = np.empty(np.broadcast_shapes(f_b.shape, v_b.shape), dtype=np.float64)
    a_b[..., 0] = f_b[..., 0] + w * v_b[..., 1]
    a_b[..., 1] = f_b[..., 1] - w * v_b[..., 0]
    return a_b
