"""True inertial signals, the sensors' error model (eq. (1) of the paper) and the DAQ channels.

Body frame b: x forward, y right, z down, tilted against the level vehicle by a constant roll
and pitch: C_n^b = R_x(roll) R_y(pitch) R_z(psi) (3-2-1 Euler angles, psi = heading).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from fusion.simulate.params import SimParams
from fusion.simulate.trajectory import Kinematics

FloatArray = npt.NDArray[np.float64]

EARTH_RATE_RAD_S = 7.292115e-5
ADC_LSB_V = 20.0 / 65536.0  # 16 bits over +-10 V
AXES = ("x", "y", "z")


# --------------------------------------------------------------------------------------------
# Rotations and the true inertial signals
# --------------------------------------------------------------------------------------------
def tilt_matrix(roll_rad: float, pitch_rad: float) -> FloatArray:
    """C_l^b = R_x(roll) R_y(pitch): level vehicle frame l -> tilted body frame b."""
    cr, sr = math.cos(roll_rad), math.sin(roll_rad)
    cp, sp = math.cos(pitch_rad), math.sin(pitch_rad)
    r_x = np.array([[1.0, 0.0, 0.0], [0.0, cr, sr], [0.0, -sr, cr]])
    r_y = np.array([[cp, 0.0, -sp], [0.0, 1.0, 0.0], [sp, 0.0, cp]])
    return r_x @ r_y


def c_n_to_b(psi_rad: FloatArray, roll_rad: float, pitch_rad: float) -> FloatArray:
    """C_n^b for each heading, shape (n, 3, 3)."""
    c, s = np.cos(psi_rad), np.sin(psi_rad)
    r_z = np.zeros((len(psi_rad), 3, 3))
    r_z[:, 0, 0] = c
    r_z[:, 0, 1] = s
    r_z[:, 1, 0] = -s
    r_z[:, 1, 1] = c
    r_z[:, 2, 2] = 1.0
    return tilt_matrix(roll_rad, pitch_rad)[None, :, :] @ r_z


def earth_rate_n_rad_s(lat_deg: float) -> FloatArray:
    lat = math.radians(lat_deg)
    return EARTH_RATE_RAD_S * np.array([math.cos(lat), 0.0, -math.sin(lat)])


def true_inertial(kin: Kinematics, p: SimParams) -> tuple[FloatArray, FloatArray]:
    """True specific force f_b (m/s^2) and body rate omega_b (rad/s, inertial), shape (n, 3).

    f_b = C_n^b (a_n - g_n), g_n = (0, 0, g) (the paper's eq. (3) model: no g variation);
    with ``p.coriolis`` also + C_n^b (2 Omega_n x v_n).
    omega_b = C_l^b (0, 0, d psi/dt) + C_n^b Omega_n (earth rate, if ``p.earth_rate``).
    """
    roll = math.radians(p.tilt_roll_deg)
    pitch = math.radians(p.tilt_pitch_deg)
    cnb = c_n_to_b(kin.psi_rad, roll, pitch)
    n = len(kin.tau_s)
    f_n = np.zeros((n, 3))
    f_n[:, :2] = kin.a_ne_m_s2
    f_n[:, 2] = -p.g_m_s2
    omega_ie_n = earth_rate_n_rad_s(p.base_lat_deg)
    if p.coriolis:
        v_n = np.zeros((n, 3))
        v_n[:, :2] = kin.v_ne_m_s
        f_n += 2.0 * np.cross(omega_ie_n[None, :], v_n)
    f_b = np.einsum("kij,kj->ki", cnb, f_n)
    down_b = tilt_matrix(roll, pitch)[:, 2]
    omega_b = kin.omega_z_rad_s[:, None] * down_b[None, :]
    if p.earth_rate:
        omega_b = omega_b + np.einsum("kij,j->ki", cnb, omega_ie_n)
    return f_b, omega_b


# --------------------------------------------------------------------------------------------
# Sensor coefficients: the truth of this power-on and the calibration file's older values
# --------------------------------------------------------------------------------------------
def _acc_axis_truth(rng: np.random.Generator) -> dict[str, Any]:
    return {
        "k0_V": float(rng.uniform(-0.04, 0.04)),
        "k01_V_per_s": float(rng.normal(0.0, 4e-6)),
        "k02_V_per_s2": float(rng.normal(0.0, 1e-9)),
        "k1_V_per_g": float(rng.uniform(2.02, 2.09)),
        "k2_V_per_g2": float(rng.normal(0.0, 3e-3)),
        "k3_V_per_g3": float(rng.normal(0.0, 1e-3)),
        "k_no_V_per_g": [float(x) for x in rng.normal(0.0, 6e-3, 2)],
        "k_cc_V_per_g2": [float(x) for x in rng.normal(0.0, 8e-4, 2)],
        "k41_V_per_degC": float(rng.normal(-2.5e-4, 1.2e-4)),
        "k42_V_per_degC2": float(rng.normal(0.0, 4e-6)),
    }


def _gyro_axis_truth(rng: np.random.Generator) -> dict[str, Any]:
    return {
        "k0_V": float(rng.uniform(2.48, 2.52)),
        "k1_V_per_deg_s": float(rng.uniform(0.0195, 0.0205)),
        "k41_V_per_degC": float(rng.normal(0.0, 1e-4)),
        "k42_V_per_degC2": float(rng.normal(0.0, 1e-6)),
    }


def _perturbed(
    truth: dict[str, Any], rng: np.random.Generator, k0_sd_V: float, rel: float
) -> dict[str, Any]:
    """The calibration file's values: an earlier power-on (k0) and a slightly older fit."""
    out: dict[str, Any] = {}
    for key, value in truth.items():
        if key == "k0_V":
            out[key] = float(value + rng.normal(0.0, k0_sd_V))
        elif isinstance(value, list):
            out[key] = [
                float(v * (1.0 + rng.normal(0.0, 20 * rel)) + rng.normal(0.0, 2e-5)) for v in value
            ]
        elif key.startswith("k41") or key.startswith("k42"):
            out[key] = float(value * (1.0 + rng.normal(0.0, 0.05)))
        else:
            out[key] = float(value * (1.0 + rng.normal(0.0, rel)))
    return out


@dataclass(frozen=True)
class SensorCoefficients:
    truth: dict[str, Any]  # {"accelerometer": {x,y,z}, "gyroscope": {x,y,z}, "temperature": ..}
    calibration_file: dict[str, Any]  # the imu-calibration/1 document

    @classmethod
    def draw(cls, rng: np.random.Generator, p: SimParams) -> SensorCoefficients:
        acc = {a: _acc_axis_truth(rng) for a in AXES}
        gyro = {a: _gyro_axis_truth(rng) for a in AXES}
        temp = {"offset_V": 0.0, "scale_degC_per_V": 100.0}
        acc_file = {a: _perturbed(acc[a], rng, p.acc_turn_on_sd_V, 2e-4) for a in AXES}
        gyro_file = {a: _perturbed(gyro[a], rng, p.gyro_turn_on_sd_V, 1e-3) for a in AXES}
        truth = {"accelerometer": acc, "gyroscope": gyro, "temperature": temp}
        doc = {
            "format": "imu-calibration/1",
            "g_m_s2": p.g_m_s2,
            "note": (
                "accelerometer terms follow eq. (1): u = k0 + k01 t + k02 t^2 + k1 f + k2 f^2 "
                "+ k3 f^3 + k_no . f_other + k_cc . f f_other + k41 T + k42 T^2, f in g, t in s "
                "since the first sample, T in degC; k0 from an earlier power-on"
            ),
            "accelerometer": acc_file,
            "gyroscope": gyro_file,
            "temperature": dict(temp),
        }
        return cls(truth, doc)


def accelerometer_volts(
    f_g: FloatArray, t_s: FloatArray, temp_degC: FloatArray, coeffs: dict[str, Any]
) -> FloatArray:
    """Eq. (1) without dead zone and hysteresis, for the three axes; f_g shape (n, 3) in g."""
    u = np.empty_like(f_g)
    for i, axis in enumerate(AXES):
        k = coeffs[axis]
        o1, o2 = [j for j in range(3) if j != i]
        f = f_g[:, i]
        u[:, i] = (
            k.get("k0_V", 0.0)
            + k.get("k01_V_per_s", 0.0) * t_s
            + k.get("k02_V_per_s2", 0.0) * t_s**2
            + k["k1_V_per_g"] * f
            + k.get("k2_V_per_g2", 0.0) * f**2
            + k.get("k3_V_per_g3", 0.0) * f**3
            + k.get("k_no_V_per_g", [0.0, 0.0])[0] * f_g[:, o1]
            + k.get("k_no_V_per_g", [0.0, 0.0])[1] * f_g[:, o2]
            + k.get("k_cc_V_per_g2", [0.0, 0.0])[0] * f * f_g[:, o1]
            + k.get("k_cc_V_per_g2", [0.0, 0.0])[1] * f * f_g[:, o2]
            + k.get("k41_V_per_degC", 0.0) * temp_degC
            + k.get("k42_V_per_degC2", 0.0) * temp_degC**2
        )
    return u


def gyroscope_volts(
    w_deg_s: FloatArray, temp_degC: FloatArray, coeffs: dict[str, Any]
) -> FloatArray:
    """u = k0 + k1 w + k41 T + k42 T^2 per axis; w_deg_s shape (n, 3)."""
    u = np.empty_like(w_deg_s)
    for i, axis in enumerate(AXES):
        k = coeffs[axis]
        u[:, i] = (
            k["k0_V"]
            + k["k1_V_per_deg_s"] * w_deg_s[:, i]
            + k.get("k41_V_per_degC", 0.0) * temp_degC
            + k.get("k42_V_per_degC2", 0.0) * temp_degC**2
        )
    return u


def gauss_markov(
    rng: np.random.Generator, n: int, dt_s: float, sigma: float, tau_s: float, shape: int = 1
) -> FloatArray:
    """First-order Gauss-Markov sequences (stationary start), shape (n, shape)."""
    if sigma <= 0.0 or n == 0:
        return np.zeros((n, shape))
    phi = math.exp(-dt_s / tau_s)
    q = sigma * math.sqrt(1.0 - phi * phi)
    out = np.empty((n, shape))
    from scipy.signal import lfilter  # here, not at import (slow to load)

    for j in range(shape):
        w = rng.standard_normal(n)
        x0 = sigma * rng.standard_normal()
        y, _ = lfilter([q], [1.0, -phi], w, zi=np.array([phi * x0]))
        out[:, j] = y
    return out


def temperature_degC(rng: np.random.Generator, tau_s: FloatArray, p: SimParams) -> FloatArray:
    """Slow warm-up drift of a few degC plus a gentle wander."""
    t_start = p.temp_start_degC if p.temp_start_degC is not None else float(rng.uniform(20, 26))
    phase = rng.uniform(0.0, 2.0 * np.pi)
    return (
        t_start
        + p.temp_drift_degC * (1.0 - np.exp(-tau_s / p.temp_tau_s))
        + 0.3 * np.sin(2.0 * np.pi * tau_s / 1500.0 + phase)
        - 0.3 * math.sin(phase)
    )


def quantise_V(u: FloatArray) -> FloatArray:
    """16-bit conversion over +-10 V."""
    code = np.clip(np.round(u / ADC_LSB_V), -32768, 32767)
    return code * ADC_LSB_V


# --------------------------------------------------------------------------------------------
# Time reference channel: PPS OR manual marker, seen through a first-order analog edge
# --------------------------------------------------------------------------------------------
def merge_pulses(on_s: FloatArray, off_s: FloatArray) -> tuple[FloatArray, FloatArray]:
    """OR of high intervals [on, off): overlapping or touching intervals merge."""
    order = np.argsort(on_s)
    on = np.asarray(on_s, dtype=np.float64)[order]
    off = np.asarray(off_s, dtype=np.float64)[order]
    m_on: list[float] = []
    m_off: list[float] = []
    for a, b in zip(on, off, strict=True):
        if m_on and a <= m_off[-1]:
            m_off[-1] = max(m_off[-1], b)
        else:
            m_on.append(float(a))
            m_off.append(float(b))
    return np.array(m_on), np.array(m_off)


def time_reference_volts(
    t_s: FloatArray, on_s: FloatArray, off_s: FloatArray, high_V: float, tau_s: float,
    *, fall_tau_s: float | None = None,
) -> FloatArray:
    """Noise-free channel at times t for merged pulses [on, off) (same time scale as t).

    Rise: high (1 - exp(-(t - on)/tau)); fall: the level reached at ``off`` times
    exp(-(t - off)/tau_fall), tau_fall = ``fall_tau_s`` (None: tau; 0: a sharp fall). Only the
    latest pulse matters (pulses are >= 0.4 s apart, tau ~ ms).
    """
    u = np.zeros_like(t_s)
    if len(on_s) == 0:
        return u
    i = np.searchsorted(on_s, t_s, side="right") - 1
    has = i >= 0
    ii = np.clip(i, 0, None)
    on = on_s[ii]
    off = off_s[ii]
    if tau_s <= 0.0:
        return np.where(has & (t_s < off), high_V, 0.0)
    tau_f = tau_s if fall_tau_s is None else fall_tau_s
    rising = has & (t_s < off)
    u = np.where(rising, high_V * (1.0 - np.exp(-(t_s - on) / tau_s)), u)
    if tau_f <= 0.0:
        return u
    level_off = high_V * (1.0 - np.exp(-(off - on) / tau_s))
    falling = has & (t_s >= off)
    u = np.where(falling, level_off * np.exp(-np.clip(t_s - off, 0, None) / tau_f), u)
    return u
