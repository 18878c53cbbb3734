"""``AugmentedSettings``: the knobs of the augmented error-state filter, validated at the boundary.

A settings document is a JSON object; every key is optional, unknown keys are refused by name
(``fusion.errors.ConfigError(key, message)``). The defaults are the values tuned on the shared
sample and checked on simulated recordings of other seeds (tests/fusion/test_augmented.py):

* sensor white noise a little above the simulator's (acc 7e-4 g and gyro 0.04 deg/s per 25 Hz
  sample = 1.4e-3 m/s^2/sqrt(Hz) and 1.4e-4 rad/s/sqrt(Hz)) to cover what the 2-D model leaves
  out (levelling with a constant tilt, vertical motion, calibration residuals);
* in-run biases as first-order Gauss-Markov processes with the simulator's order of magnitude
  (1e-4 g / 300 s, 0.003 deg/s / 400 s), a little wider for the same reason.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from typing import Any

from fusion.errors import ConfigError
from fusion.validation import config_number as _num

__all__ = ["BIAS_MODELS", "FORMULATIONS", "TURN_ON_BIAS_PRIORS", "AugmentedSettings"]

BIAS_MODELS = ("gauss_markov", "random_walk")
#: "ekf": closed loop, relinearised about the corrected estimate at every step (see
#: fusion.nav.models.augmented); "lkf": open loop about the free-running INS (the paper's choice)
FORMULATIONS = ("ekf", "lkf")
#: one-sigma turn-on biases by sensor class, the bias states' prior when no rest phase
#: measured them (acc x/y in m/s^2 after the in-motion levelling, gyro z in rad/s):
#: "daq": the paper's IMU, whose calibration file holds the k0 of an earlier power-on (the
#: simulator draws the change with 0.02 V / 2.05 V/g = 10 mg and 0.6 mV / 0.02 V/(deg/s) =
#: 0.03 deg/s); "imu_log": a consumer or automotive MEMS IMU (turn-on gyro bias of tenths of a
#: degree per second, accelerometer some mg after levelling)
TURN_ON_BIAS_PRIORS: dict[str, tuple[float, float]] = {
    "daq": (0.1, 8.7e-4),  # 0.1 m/s^2, 0.05 deg/s
    "imu_log": (0.1, 8.7e-3),  # 0.1 m/s^2, 0.5 deg/s
}
# keys whose value may be 0 (0 = the steady-state sigma: the rest phase measured the biases)
_ZERO_ALLOWED = ("acc_bias_p0_m_s2", "gyro_bias_p0_rad_s")
#: the range of every numeric setting ((0, 1e6]; [0, 1e6] for those that may be 0) and of the
#: lever arm's components, in the units of the key's name
NUMBER_RANGE = (0.0, 1e6)
LEVER_ARM_RANGE_M = (-10.0, 10.0)
#: what each setting does (the dashboard shows these next to the inputs)
HELP: dict[str, str] = {
    "formulation": "ekf: closed loop, relinearised about the corrected estimate each step; "
    "lkf: open loop about the free INS (the paper)",
    "bias_model": "in-run biases as first-order Gauss-Markov processes or random walks",
    "acc_bias_sigma_m_s2": "accelerometer bias: steady-state sigma (GM) / sigma reached after "
    "tau (RW)",
    "acc_bias_tau_s": "accelerometer bias correlation time",
    "gyro_bias_sigma_rad_s": "gyro z bias: steady-state sigma (GM) / sigma after tau (RW)",
    "gyro_bias_tau_s": "gyro z bias correlation time",
    "acc_bias_p0_m_s2": "initial sigma of the accelerometer bias states (0: the steady-state "
    "sigma; widened to the sensor class's turn-on bias without a rest phase)",
    "gyro_bias_p0_rad_s": "initial sigma of the gyro z bias state (0: the steady-state sigma; "
    "widened to the sensor class's turn-on bias without a rest phase)",
    "scale_factors": "add scale-factor error states of gyro z and acc x (random constants)",
    "acc_scale_sigma": "initial sigma of the acc x scale factor (dimensionless)",
    "gyro_scale_sigma": "initial sigma of the gyro z scale factor (dimensionless)",
    "acc_noise_m_s2_sqrt_hz": "accelerometer white noise (velocity random walk)",
    "gyro_noise_rad_s_sqrt_hz": "gyro white noise (angle random walk)",
    "pos_noise_m_sqrt_hz": "small process-noise floor on position",
    "nhc": "non-holonomic constraint: zero lateral body velocity while moving",
    "nhc_sigma_m_s": "sigma of the NHC pseudo-measurement",
    "nhc_every_s": "interval of NHC updates",
    "nhc_min_speed_m_s": "NHC only above this speed",
    "zupt": "zero-velocity (and zero yaw-rate) updates while standing",
    "zupt_sigma_m_s": "sigma of the ZUPT pseudo-measurement",
    "zupt_yaw_rate": "also a zero yaw-rate update at standstill",
    "zupt_every_s": "interval of ZUPT updates",
    "zupt_window_s": "window of the standstill test (variance / mean of gyro z and acc x/y)",
    "zupt_acc_std_m_s2": "standstill: max std of acc x/y in the window",
    "zupt_gyro_std_rad_s": "standstill: max std of gyro z in the window",
    "zupt_acc_mean_m_s2": "standstill: max |mean| of acc x/y in the window",
    "zupt_gyro_mean_rad_s": "standstill: max |mean| of gyro z in the window",
    "zupt_max_speed_m_s": "standstill: the filter's own speed must be below this",
    "noise_floor_from_rest": "raise the noise, ZUPT thresholds (and, after gyro-attitude "
    "levelling, the acc bias) to what the recording's rest phase shows; never lowers them (the "
    "solution's metrics list what was raised)",
    "lever_arm_b_m": "antenna centre minus IMU in the body frame: x (forward), y (right)",
}


def zero_allowed(key: str) -> bool:
    """Settings whose value may be 0 (the position noise floor, the bias states' p0)."""
    return key.startswith("pos_noise") or key in _ZERO_ALLOWED


@dataclass(frozen=True)
class AugmentedSettings:
    """Settings of ``fusion.nav.models.augmented.run_augmented`` (frozen; JSON round trip)."""

    formulation: str = "ekf"
    # --- sensor errors as states
    bias_model: str = "gauss_markov"
    acc_bias_sigma_m_s2: float = 5.0e-3  # steady-state sigma (GM) / sigma reached after tau (RW)
    acc_bias_tau_s: float = 300.0
    gyro_bias_sigma_rad_s: float = 1.0e-4
    gyro_bias_tau_s: float = 400.0
    # initial sigma of the bias states (0: the steady-state sigma above, the prior after a rest
    # phase); the preparation stage widens it to TURN_ON_BIAS_PRIORS without a rest phase
    acc_bias_p0_m_s2: float = 0.0
    gyro_bias_p0_rad_s: float = 0.0
    scale_factors: bool = False  # + scale-factor errors of gyro z and acc x (random constants)
    acc_scale_sigma: float = 5.0e-3  # initial sigma (dimensionless)
    gyro_scale_sigma: float = 5.0e-3
    # --- physical process noise (white sensor noise), and a small floor on position
    acc_noise_m_s2_sqrt_hz: float = 5.0e-3  # velocity random walk
    gyro_noise_rad_s_sqrt_hz: float = 3.0e-4  # angle random walk
    pos_noise_m_sqrt_hz: float = 1.0e-3
    # --- pseudo-measurements of a car
    nhc: bool = True  # zero lateral body velocity while moving
    nhc_sigma_m_s: float = 0.05
    nhc_every_s: float = 0.2
    nhc_min_speed_m_s: float = 0.5
    zupt: bool = True  # zero velocity (+ zero yaw rate) while standing
    zupt_sigma_m_s: float = 0.01
    zupt_yaw_rate: bool = True
    zupt_every_s: float = 0.2
    zupt_window_s: float = 1.0  # windowed variance / mean test on gyro z and acc x/y
    zupt_acc_std_m_s2: float = 0.03
    zupt_gyro_std_rad_s: float = 0.005
    zupt_acc_mean_m_s2: float = 0.05
    zupt_gyro_mean_rad_s: float = 0.005
    zupt_max_speed_m_s: float = 0.3  # and the filter's own speed must be below this
    # --- floors from the recording's rest phase (fusion.nav.models.rest_floors): the noise and
    # ZUPT thresholds (and, after gyro-attitude levelling, the acc bias) are raised to what the
    # rest phase shows, never lowered
    noise_floor_from_rest: bool = True
    # --- geometry
    lever_arm_b_m: tuple[float, float] = (0.0, 0.0)  # antenna centre minus IMU, body x/y
    # smoothing and the interval-mean inputs are the top-level FilterConfig keys ``smoother``
    # and ``interval_mean_inputs`` (one default each, for every model): the inputs arrive here
    # as the preparation stage (fusion.preparation) made them

    # ------------------------------------------------------------------ helpers
    @property
    def n_states(self) -> int:
        return 10 if self.scale_factors else 8

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["lever_arm_b_m"] = list(self.lever_arm_b_m)
        return d

    @classmethod
    def schema(cls) -> list[dict[str, Any]]:
        """Every setting: type, default, choices or range, description (for the dashboard; the
        ranges are the ones ``from_dict`` checks)."""
        out: list[dict[str, Any]] = []
        dflt = cls()
        for f in fields(cls):
            v = getattr(dflt, f.name)
            d: dict[str, Any] = {"key": f.name, "description": HELP.get(f.name, "")}
            if f.name == "lever_arm_b_m":
                lo, hi = LEVER_ARM_RANGE_M
                d.update(type="vector", length=2, default=list(v), minimum=lo, maximum=hi,
                         exclusive_minimum=False)
            elif isinstance(v, bool):
                d.update(type="boolean", default=v)
            elif isinstance(v, str):
                d.update(type="choice", default=v,
                         choices=list(BIAS_MODELS if f.name == "bias_model" else FORMULATIONS))
            else:
                lo, hi = NUMBER_RANGE
                d.update(type="number", default=v, minimum=lo, maximum=hi,
                         exclusive_minimum=not zero_allowed(f.name))
            out.append(d)
        return out

    @classmethod
    def from_dict(cls, doc: dict[str, Any] | None) -> AugmentedSettings:
        """Validate a settings document (None or {} -> the defaults)."""
        if doc is None:
            return cls()
        if not isinstance(doc, dict):
            raise ConfigError("augmented", f"must be a JSON object, got {type(doc).__name__}")
        known = {f.name: f for f in fields(cls)}
        kw: dict[str, Any] = {}
        for key, v in doc.items():
            if key not in known:
                raise ConfigError(key, f"unknown key (allowed: {', '.join(sorted(known))})")
            default = getattr(cls(), key)
            if key == "lever_arm_b_m":
                if not isinstance(v, list | tuple) or len(v) != 2:
                    raise ConfigError(key, f"must be [x_m, y_m], got {v!r}")
                kw[key] = (_num(f"{key}[0]", v[0], *LEVER_ARM_RANGE_M, lo_open=False),
                           _num(f"{key}[1]", v[1], *LEVER_ARM_RANGE_M, lo_open=False))
            elif isinstance(default, bool):
                if not isinstance(v, bool):
                    raise ConfigError(key, f"must be true or false, got {v!r}")
                kw[key] = v
            elif isinstance(default, str):
                allowed = BIAS_MODELS if key == "bias_model" else FORMULATIONS
                if v not in allowed:
                    raise ConfigError(key, f"must be one of {', '.join(allowed)}, got {v!r}")
                kw[key] = v
            else:
                kw[key] = _num(key, v, *NUMBER_RANGE, lo_open=not zero_allowed(key))
        return cls(**kw)
