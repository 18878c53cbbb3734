"""fusion.nav.models.rest_floors: sensor-setting floors from the rest phase, raised, never
lowered."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from fusion.nav.models.rest_floors import ACC_FACTOR, apply_rest_floors, rest_noise_floors
from fusion.nav.models.settings import AugmentedSettings
from fusion.pipeline import load_recording, parse_config, preprocess
from fusion.preparation import effective_config

RATE_HZ = 100.0


def _rest(acc_sd: float, gyro_sd: float, n: int = 3000, seed: int = 3
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    t = np.arange(n) / RATE_HZ
    f = rng.normal(0.0, acc_sd, (n, 3)) + np.array([0.0, 0.0, -9.8])
    w = rng.normal(0.0, gyro_sd, (n, 3))
    return f, w, t


def test_floors_follow_the_rest_noise() -> None:
    f, w, t = _rest(acc_sd=0.1, gyro_sd=0.005)
    fl = rest_noise_floors(f, w, t, 0, t.size)
    floors = fl["floors"]
    assert floors["acc_noise_m_s2_sqrt_hz"] == pytest.approx(ACC_FACTOR * 0.1 / 10.0, rel=0.05)
    assert floors["gyro_noise_rad_s_sqrt_hz"] == pytest.approx(0.005 / 10.0, rel=0.05)
    assert floors["zupt_acc_std_m_s2"] == pytest.approx(0.125, rel=0.05)
    assert floors["zupt_gyro_std_rad_s"] == pytest.approx(0.0075, rel=0.05)
    assert "acc_bias_sigma_m_s2" not in floors  # no attitude levelling: no bias floor
    fl_att = rest_noise_floors(f, w, t, 0, t.size, attitude_tau_s=10.0)
    # g * ARW_y * sqrt(tau / 2) = 9.81 * 5e-4 * sqrt(5)
    assert fl_att["floors"]["acc_bias_sigma_m_s2"] == pytest.approx(
        9.80665 * 5e-4 * math.sqrt(5.0), rel=0.05)
    assert fl_att["floors"]["acc_bias_tau_s"] == 30.0


def test_floors_raise_and_never_lower() -> None:
    f, w, t = _rest(acc_sd=0.1, gyro_sd=0.005)
    floors = rest_noise_floors(f, w, t, 0, t.size, attitude_tau_s=10.0)["floors"]
    st, raised = apply_rest_floors(AugmentedSettings(), floors)
    assert st.acc_noise_m_s2_sqrt_hz == pytest.approx(floors["acc_noise_m_s2_sqrt_hz"])
    assert st.acc_bias_tau_s == 30.0 and "acc_bias_tau_s" in raised
    assert raised["zupt_acc_std_m_s2"]["given"] == 0.03
    loud = AugmentedSettings(acc_noise_m_s2_sqrt_hz=0.5, acc_bias_sigma_m_s2=1.0,
                             acc_bias_tau_s=500.0)
    st2, raised2 = apply_rest_floors(loud, floors)
    assert st2.acc_noise_m_s2_sqrt_hz == 0.5 and "acc_noise_m_s2_sqrt_hz" not in raised2
    assert st2.acc_bias_sigma_m_s2 == 1.0 and st2.acc_bias_tau_s == 500.0  # tau follows sigma
    off = AugmentedSettings(noise_floor_from_rest=False)
    st3, raised3 = apply_rest_floors(off, floors)
    assert st3 is off and raised3 == {}


def test_quiet_rest_raises_nothing() -> None:
    f, w, t = _rest(acc_sd=0.002, gyro_sd=1e-4)
    st, raised = apply_rest_floors(
        AugmentedSettings(), rest_noise_floors(f, w, t, 0, t.size)["floors"])
    assert raised == {} and st == AugmentedSettings()


def test_sample_keeps_its_settings(sample_dir: Path) -> None:
    """The 1998 sample's IMU is what the defaults were tuned for: no floor above them."""
    pre = preprocess(load_recording(sample_dir))
    cfg = parse_config({"model": "augmented"})
    run_cfg, info = effective_config(pre, cfg)
    assert info["raised"] == {}
    assert run_cfg == cfg
    assert info["floors"]["acc_noise_m_s2_sqrt_hz"] < cfg.augmented.acc_noise_m_s2_sqrt_hz
    assert effective_config(pre, parse_config({}))[1] == {}  # the paper's LKF: nothing
