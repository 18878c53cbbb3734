"""Calibration reader: the sample file and every refusal, by key."""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import pytest

from fusion.io import AccelCoeffs, parse_calibration, read_calibration

MINIMAL: dict[str, Any] = {
    "format": "imu-calibration/1",
    "accelerometer": {a: {"k1_V_per_g": 2.0} for a in "xyz"},
    "gyroscope": {"z": {"k1_V_per_deg_s": 0.02}},
    "temperature": {"scale_degC_per_V": 100.0},
}


def test_sample(sample_dir: Path) -> None:
    doc = json.loads((sample_dir / "calibration.json").read_text())
    cal = read_calibration(sample_dir / "calibration.json")
    assert cal.g_m_s2 == doc["g_m_s2"]
    for axis in "xyz":
        acc = cal.accelerometer[axis]
        for key, value in doc["accelerometer"][axis].items():
            expected = tuple(value) if isinstance(value, list) else value
            assert getattr(acc, key) == expected, key
        gyro = cal.gyroscope[axis]
        for key, value in doc["gyroscope"][axis].items():
            assert getattr(gyro, key) == value, key
        assert gyro.k42_V_per_degC2 == 0.0  # absent in the file: 0
    assert cal.temperature.scale_degC_per_V == doc["temperature"]["scale_degC_per_V"]
    assert cal.temperature.offset_V == doc["temperature"]["offset_V"]


def test_defaults() -> None:
    cal = parse_calibration(copy.deepcopy(MINIMAL), "c.json")
    assert cal.g_m_s2 == 9.80665
    assert cal.accelerometer["y"] == AccelCoeffs(k1_V_per_g=2.0)
    assert cal.accelerometer["y"].k_no_V_per_g == (0.0, 0.0)
    assert set(cal.gyroscope) == {"z"}
    assert cal.temperature.offset_V == 0.0
    doc = copy.deepcopy(MINIMAL)
    del doc["format"]  # a missing format is accepted
    doc["note"] = "free text at the top is allowed"
    assert parse_calibration(doc, "c.json").accelerometer["x"].k1_V_per_g == 2.0


def _set(doc: dict[str, Any], dotted: str, value: Any) -> None:
    keys = dotted.split(".")
    for k in keys[:-1]:
        doc = doc[k]
    if value is _DELETE:
        del doc[keys[-1]]
    else:
        doc[keys[-1]] = value


_DELETE = object()


@pytest.mark.parametrize(
    ("key", "value", "field", "match"),
    [
        ("format", "imu-calibration/2", "format", "expected"),
        ("g_m_s2", 9.5, "g_m_s2", "9.7 .. 9.9"),
        ("g_m_s2", "9.81", "g_m_s2", "expected a number"),
        ("accelerometer.y.k1_V_per_g", _DELETE, "accelerometer.y.k1_V_per_g", "missing"),
        ("accelerometer.y.k1_V_per_g", 0.0, "accelerometer.y.k1_V_per_g", "zero"),
        ("accelerometer.x.k2_V_per_g", 0.1, "accelerometer.x.k2_V_per_g", "unknown key"),
        ("accelerometer.z.k_no_V_per_g", [0.1], "accelerometer.z.k_no_V_per_g", "list of 2"),
        (
            "accelerometer.z.k_cc_V_per_g2",
            [0.1, "a"],
            "accelerometer.z.k_cc_V_per_g2[1]",
            "expected a number",
        ),
        ("accelerometer.z.k0_V", True, "accelerometer.z.k0_V", "expected a number"),
        ("accelerometer.z.k0_V", 1e999, "accelerometer.z.k0_V", "not finite"),
        ("accelerometer.z", _DELETE, "accelerometer.z", "missing"),
        ("accelerometer.w", {"k1_V_per_g": 2.0}, "accelerometer.w", "unknown key"),
        ("accelerometer.x", [1, 2], "accelerometer.x", "expected an object"),
        ("accelerometer", _DELETE, "accelerometer", "missing"),
        ("gyroscope.z", _DELETE, "gyroscope.z", "missing"),
        ("gyroscope.z.k1_V_per_deg_s", 0, "gyroscope.z.k1_V_per_deg_s", "zero"),
        ("gyroscope.z.k1_V_per_g", 1.0, "gyroscope.z.k1_V_per_g", "unknown key"),
        ("temperature.scale_degC_per_V", 0.0, "temperature.scale_degC_per_V", "zero"),
        ("temperature.gain", 1.0, "temperature.gain", "unknown key"),
        ("temperature", _DELETE, "temperature", "missing"),
    ],
)
def test_refusals(raises_at, key: str, value: Any, field: str, match: str) -> None:
    doc = copy.deepcopy(MINIMAL)
    _set(doc, key, value)
    raises_at(lambda: parse_calibration(doc, "cal.json"), file="cal.json", field=field, match=match)


@pytest.mark.parametrize(
    ("text", "line", "match"),
    [
        ('{"format": "imu-calibration/1",\n "g_m_s2": 9.8,,\n}', 2, "not valid JSON"),
        ('{"g_m_s2":\n NaN}', 2, "NaN is not a finite number"),
        ("[1, 2]", None, "expected a JSON object"),
        ("", None, "empty file"),
    ],
)
def test_file_errors(tmp_path: Path, raises_at, text: str, line: int | None, match: str) -> None:
    p = tmp_path / "c.json"
    p.write_text(text)
    raises_at(
        lambda: read_calibration(p, display_name="calibration.json"),
        file="calibration.json",
        line=line,
        match=match,
    )
