"""fusion.sensors.mounting_check: a yaw error of the mounting mixes a_x into f_y on straights."""

from __future__ import annotations

import math

import numpy as np

from fusion.sensors.mounting_check import residual_yaw


def _straight_drive(delta_deg: float, seed: int = 2) -> tuple[np.ndarray, ...]:
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, 600.0, 0.01)
    a_x = 1.2 * np.sin(2 * np.pi * t / 40.0)  # speeding up and slowing down, straight
    d = math.radians(delta_deg)
    f = np.column_stack([a_x * math.cos(d), a_x * math.sin(d), np.full(t.size, -9.8)])
    f[:, :2] += rng.normal(0.0, 0.1, (t.size, 2))  # vibration
    return f, np.zeros(t.size), np.full(t.size, 10.0), t


def test_yaw_error_is_recovered_with_its_sign() -> None:
    for delta in (-3.0, 2.0, 5.0):
        r = residual_yaw(*_straight_drive(delta))
        assert r["significant"]
        assert abs(r["residual_yaw_deg"] - delta) < 0.3
        assert "mounting looks off" in r["note"]


def test_right_mounting_and_no_signal() -> None:
    r = residual_yaw(*_straight_drive(0.0))
    assert not r["significant"] and abs(r["residual_yaw_deg"]) < 0.3
    f, w, v, t = _straight_drive(3.0)
    turning = residual_yaw(f, np.full(t.size, 0.2), v, t)  # always turning: nothing to use
    assert turning["residual_yaw_deg"] is None and "too few" in turning["note"]
