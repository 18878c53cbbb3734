"""An IMU tilted against the car with no mounting declared: the slope modes against the truth.

The drive of ``test_imulog_hills`` (stops and goes, three turns up to 25 deg/s, the car pitching
0.5 deg per m/s^2 on its suspension), once on a flat, level road and once over its terrain
(a 10 % ramp, hills, a banked bend), with the IMU rolled / pitched against the body by a small
(0.5 / -0.6 deg) and a larger (2.5 / -3.0 deg) tilt that the loader is not told about.

At rest the tilt and the accelerometer biases are one constant; the rest levelling of "none" and
"gps_grade" removes it from f_x / f_y for the whole drive. The gyro attitude of "attitude" is
the IMU's, and while moving its pitch is held to the GPS road grade: held to the grade alone it
went to the car's pitch, not the IMU's, and left ``g sin(tilt) + b_x`` in the levelled f_x
(0.07 m/s^2 here; forward 0.17 -> 1.04 m with the larger tilt, the paper's LKF 0.68 m where
"none" gives 0.22 m). Held to the grade plus the running estimate of the IMU's pitch against the
road (``fusion.sensors.attitude.estimate_pitch_offset``), it is better than both other modes on
the flat road, whatever the tilt, and still far better on the hills.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest
from test_imulog_hills import ACC_BIAS_M_S2, G, _drive, _forward_rms, _load, write_recording

from fusion.pipeline import Preprocessed

SMALL = (0.5, -0.6, 0.0)
LARGE = (2.5, -3.0, 0.0)


def _recording(tmp_path_factory: pytest.TempPathFactory, terrain: bool,
               tilt: tuple[float, float, float]) -> Path:
    d = tmp_path_factory.mktemp("tilt")
    write_recording(d, _drive(terrain=terrain), [tilt])
    return d


@pytest.fixture(scope="module")
def flat_small(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _recording(tmp_path_factory, False, SMALL)


@pytest.fixture(scope="module")
def flat_large(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _recording(tmp_path_factory, False, LARGE)


@pytest.fixture(scope="module")
def hills_large(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _recording(tmp_path_factory, True, LARGE)


@lru_cache(maxsize=16)
def _undeclared(d: Path, mode: str) -> Preprocessed:
    """The recording through the loader, no mounting declared (cached: the tests share it)."""
    return _load(d, mode, mounting_rpy_deg=[])


@lru_cache(maxsize=32)
def _rms(d: Path, mode: str, model: str = "augmented") -> tuple[float, float]:
    """(forward, smoothed) RMS at the withheld epochs, positions every 4 s (cached)."""
    return _forward_rms(_undeclared(d, mode), model=model)


def _expected_offset_deg(tilt: tuple[float, float, float]) -> float:
    """The IMU's pitch against the road as the x accelerometer sees it: tilt + b_x / g."""
    return tilt[1] + float(np.degrees(ACC_BIAS_M_S2[0] / G))


@pytest.mark.parametrize("name,tilt", [("flat_small", SMALL), ("flat_large", LARGE)])
def test_flat_road_attitude_at_least_as_good_as_the_others(
        name: str, tilt: tuple[float, float, float], request: pytest.FixtureRequest) -> None:
    d: Path = request.getfixturevalue(name)
    att = _undeclared(d, "attitude")
    pc = att.report["calibration"]["pitch_compensation"]
    # the body's pitch against the road: the undeclared tilt plus the x bias (0.18 deg)
    assert pc["pitch_offset_deg"] == pytest.approx(_expected_offset_deg(tilt), abs=0.1)
    att_f, att_s = _rms(d, "attitude")
    att_lkf, _ = _rms(d, "attitude", "paper_lkf")
    for mode in ("none", "gps_grade"):
        f, s = _rms(d, mode)
        lkf, _ = _rms(d, mode, "paper_lkf")
        print(f"{name}: {mode} forward {f:.3f} smoothed {s:.3f} LKF {lkf:.3f} m; attitude "
              f"{att_f:.3f} / {att_s:.3f} / {att_lkf:.3f} m")
        assert att_f <= f
        assert att_s <= s
        assert att_lkf <= lkf  # no bias states to take up what the levelling leaves


def test_the_tilt_does_not_matter_to_the_attitude_mode(flat_small: Path, flat_large: Path
                                                       ) -> None:
    small_f, _ = _rms(flat_small, "attitude")
    large_f, _ = _rms(flat_large, "attitude")
    assert large_f < 1.2 * small_f  # held to the grade alone: 0.17 vs 1.04 m


def test_hills_with_an_undeclared_tilt(hills_large: Path) -> None:
    none_f, _ = _rms(hills_large, "none")
    grade_f, _ = _rms(hills_large, "gps_grade")
    att_f, _ = _rms(hills_large, "attitude")
    att = _undeclared(hills_large, "attitude")
    print(f"hills, tilt {LARGE[:2]}: forward none {none_f:.3f} gps_grade {grade_f:.3f} "
          f"attitude {att_f:.3f} m")
    assert att_f < 0.1 * none_f
    assert att_f < 0.2 * grade_f
    pc = att.report["calibration"]["pitch_compensation"]
    assert pc["pitch_offset_deg"] == pytest.approx(_expected_offset_deg(LARGE), abs=0.15)


def test_a_large_offset_is_noted_a_small_one_not(flat_small: Path, flat_large: Path) -> None:
    def noted(d: Path) -> list[str]:
        notes = _undeclared(d, "attitude").report["calibration"]["notes"]
        return [n for n in notes if "pitched" in n and "against the road" in n]

    large = noted(flat_large)
    assert len(large) == 1 and "-2.8" in large[0]  # -3.0 deg + 0.18 deg of x bias
    assert "mounting_rpy_deg" in large[0]
    assert noted(flat_small) == []
