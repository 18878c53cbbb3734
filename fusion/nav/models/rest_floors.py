"""Floors on the augmented filter's sensor settings from the recording's own rest phase.

The defaults of ``AugmentedSettings`` suit the 1998 sample's IMU. A low-cost MEMS IMU in a car
with the engine running is noisier by an order of magnitude; a filter that assumes the quieter
sensor trusts its prediction too much and its ZUPT detector never fires. The rest phase shows
what the sensor does at least, so ``rest_noise_floors`` derives lower bounds from it and
``apply_rest_floors`` raises the settings to them (never lowers them):

* white noise: accelerometer ``ACC_FACTOR`` x the rest density (the rest phase sees the engine
  idling; driving adds road vibration and what the 2-D model leaves out); gyro z 1 x the rest
  density. Density = per-sample standard deviation / sqrt(sample rate).
* ZUPT detector: the windowed standard deviations at least 1.25 x (acc) and 1.5 x (gyro) the
  rest per-sample standard deviation, the window means 2.5 x and 2 x.
* when the specific force was levelled with the gyro attitude (``fusion.sensors.slopes``), the
  accelerometer bias states also carry the attitude error: steady-state sigma
  ``g * ARW_y * sqrt(tau / 2)`` (a first-order complementary filter with time constant tau
  driven by the y gyro's angle random walk ARW_y), correlation time 3 tau.

On the 1998 sample and the simulated DAQ recordings no floor is above the defaults (the
settings are unchanged); on drive_0708 the floors alone take the augmented filter with default
settings from 0.60 m to 0.32 m forward (4 s positions) and from 0.066 to 0.029 m smoothed.
``AugmentedSettings.noise_floor_from_rest = False`` turns it off.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import numpy.typing as npt

from fusion.nav.models.settings import AugmentedSettings

__all__ = ["ACC_FACTOR", "apply_rest_floors", "rest_noise_floors"]

FloatArray = npt.NDArray[np.float64]
G_M_S2 = 9.80665
ACC_FACTOR = 1.5


def rest_noise_floors(
    f_b_m_s2: FloatArray, omega_b_rad_s: FloatArray, t_s: FloatArray, rest_start_idx: int,
    rest_end_idx: int, attitude_tau_s: float | None = None,
) -> dict[str, Any]:
    """Lower bounds of the sensor settings from the rest samples (module doc).

    ``omega_b_rad_s``: (n,3) body rates (x/y may be NaN when not recorded);
    ``attitude_tau_s``: the levelling's time constant when the specific force was levelled
    with the gyro attitude, else None. Returns {"floors": {setting: value}, "basis": {...}}.
    """
    sl = slice(int(rest_start_idx), int(rest_end_idx))
    t = np.asarray(t_s, np.float64)[sl]
    if t.size < 10:
        return {"floors": {}, "basis": {"note": "rest phase too short for noise floors"}}
    rate_hz = float((t.size - 1) / (t[-1] - t[0]))
    f = np.asarray(f_b_m_s2, np.float64)[sl]
    w = np.asarray(omega_b_rad_s, np.float64)[sl]
    acc_sd = float(np.sqrt(np.mean(np.var(f[:, :2], axis=0))))
    gz_sd = float(np.std(w[:, 2]))
    sq = math.sqrt(rate_hz)
    floors: dict[str, float] = {
        "acc_noise_m_s2_sqrt_hz": ACC_FACTOR * acc_sd / sq,
        "gyro_noise_rad_s_sqrt_hz": gz_sd / sq,
        "zupt_acc_std_m_s2": 1.25 * acc_sd,
        "zupt_acc_mean_m_s2": 2.5 * acc_sd,
        "zupt_gyro_std_rad_s": 1.5 * gz_sd,
        "zupt_gyro_mean_rad_s": 2.0 * gz_sd,
    }
    basis: dict[str, Any] = {"rate_hz": rate_hz, "rest_samples": int(t.size),
                             "acc_xy_sd_m_s2": acc_sd, "gyro_z_sd_rad_s": gz_sd}
    if attitude_tau_s is not None and np.all(np.isfinite(w[:, 1])):
        arw_y = float(np.std(w[:, 1])) / sq
        att_sd = arw_y * math.sqrt(attitude_tau_s / 2.0)
        floors["acc_bias_sigma_m_s2"] = G_M_S2 * att_sd
        floors["acc_bias_tau_s"] = 3.0 * attitude_tau_s
        basis.update({"gyro_y_arw_rad_s_sqrt_hz": arw_y, "attitude_sd_deg": math.degrees(att_sd),
                      "attitude_tau_s": float(attitude_tau_s)})
    return {"floors": floors, "basis": basis}


def apply_rest_floors(st: AugmentedSettings, floors: dict[str, float]
                      ) -> tuple[AugmentedSettings, dict[str, dict[str, float]]]:
    """Raise the settings to the floors; returns the new settings and what was raised.

    The accelerometer bias correlation time follows its sigma: it is set only when the sigma
    is raised (a bias that the floor widens is the attitude error, with its own time scale).
    """
    if not st.noise_floor_from_rest:
        return st, {}
    changes: dict[str, Any] = {}
    raised: dict[str, dict[str, float]] = {}
    for key, lo in floors.items():
        if key == "acc_bias_tau_s":
            continue
        have = float(getattr(st, key))
        if lo > have:
            changes[key] = float(lo)
            raised[key] = {"given": have, "used": float(lo)}
    if "acc_bias_sigma_m_s2" in changes and "acc_bias_tau_s" in floors:
        have = float(st.acc_bias_tau_s)
        changes["acc_bias_tau_s"] = float(floors["acc_bias_tau_s"])
        raised["acc_bias_tau_s"] = {"given": have, "used": float(floors["acc_bias_tau_s"])}
    return (dataclasses.replace(st, **changes) if changes else st), raised
