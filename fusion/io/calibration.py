# ruff: noqa: N815  (field names are the JSON keys, units in the name: k0_V, scale_degC_per_V)
"""Calibration file reader (``"format": "imu-calibration/1"``, docs/formats.md).

Accelerometer model, eq. (1) of the paper without dead zone and hysteresis:
``u = k0 + k01 t + k02 t^2 + k1 f + k2 f^2 + k3 f^3 + k_no . f_o + k_cc . f f_o + k41 T + k42 T^2``.
Gyroscope: ``u = k0 + k1 w + k41 T + k42 T^2`` (w in deg/s). Temperature:
``T = (u - offset_V) * scale_degC_per_V``. Field names are the JSON keys, units in the name.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from fusion.io._common import PathLike
from fusion.io._json import Doc, load_json_object

FORMAT = "imu-calibration/1"
G_DEFAULT_M_S2 = 9.80665
AXES = ("x", "y", "z")


@dataclass(frozen=True)
class AccelCoeffs:
    """One accelerometer axis of eq. (1); missing keys are 0 except ``k1_V_per_g``."""

    k1_V_per_g: float
    k0_V: float = 0.0
    k01_V_per_s: float = 0.0
    k02_V_per_s2: float = 0.0
    k2_V_per_g2: float = 0.0
    k3_V_per_g3: float = 0.0
    k_no_V_per_g: tuple[float, float] = (0.0, 0.0)
    k_cc_V_per_g2: tuple[float, float] = (0.0, 0.0)
    k41_V_per_degC: float = 0.0
    k42_V_per_degC2: float = 0.0


@dataclass(frozen=True)
class GyroCoeffs:
    k1_V_per_deg_s: float
    k0_V: float = 0.0
    k41_V_per_degC: float = 0.0
    k42_V_per_degC2: float = 0.0


@dataclass(frozen=True)
class TempCoeffs:
    scale_degC_per_V: float
    offset_V: float = 0.0


@dataclass(frozen=True)
class Calibration:
    g_m_s2: float
    accelerometer: dict[str, AccelCoeffs]
    gyroscope: dict[str, GyroCoeffs]
    temperature: TempCoeffs
    source: str = ""
    # what the sensors can output (optional "ranges"): accelerometer_g and gyroscope_deg_s
    # full scales (+-), temperature_degC [low, high]; absent keys are not checked
    ranges: dict[str, Any] = field(default_factory=dict)


_ACCEL_SCALARS = (
    "k0_V",
    "k01_V_per_s",
    "k02_V_per_s2",
    "k2_V_per_g2",
    "k3_V_per_g3",
    "k41_V_per_degC",
    "k42_V_per_degC2",
)
_ACCEL_PAIRS = ("k_no_V_per_g", "k_cc_V_per_g2")
_GYRO_SCALARS = ("k0_V", "k41_V_per_degC", "k42_V_per_degC2")


def _accel(d: Doc) -> AccelCoeffs:
    d.refuse_unknown(("k1_V_per_g", *_ACCEL_SCALARS, *_ACCEL_PAIRS))
    kw: dict[str, Any] = {k: d.number(k, 0.0) for k in _ACCEL_SCALARS}
    for k in _ACCEL_PAIRS:
        kw[k] = d.numbers(k, 2, (0.0, 0.0))
    return AccelCoeffs(k1_V_per_g=d.number("k1_V_per_g", required=True, nonzero=True), **kw)


def _gyro(d: Doc) -> GyroCoeffs:
    d.refuse_unknown(("k1_V_per_deg_s", *_GYRO_SCALARS))
    kw = {k: d.number(k, 0.0) for k in _GYRO_SCALARS}
    return GyroCoeffs(k1_V_per_deg_s=d.number("k1_V_per_deg_s", required=True, nonzero=True), **kw)


def parse_calibration(doc: dict[str, Any], source: str) -> Calibration:
    """Validate a decoded calibration document; ``source`` names it in errors."""
    top = Doc(doc, source)
    top.check_format(FORMAT)
    g_m_s2 = top.number("g_m_s2", G_DEFAULT_M_S2)
    if not 9.7 < g_m_s2 < 9.9:
        raise top.fail("g_m_s2", f"{g_m_s2} m/s^2 is not a value of 1 g (expected 9.7 .. 9.9)")

    acc_doc = top.child("accelerometer")
    assert acc_doc is not None
    acc_doc.refuse_unknown(AXES)
    accelerometer: dict[str, AccelCoeffs] = {}
    for axis in AXES:
        axis_doc = acc_doc.child(axis)
        assert axis_doc is not None
        accelerometer[axis] = _accel(axis_doc)

    gyro_doc = top.child("gyroscope")
    assert gyro_doc is not None
    gyro_doc.refuse_unknown(AXES)
    gyroscope: dict[str, GyroCoeffs] = {}
    for axis in AXES:
        axis_doc = gyro_doc.child(axis, required=axis == "z")
        if axis_doc is not None:
            gyroscope[axis] = _gyro(axis_doc)

    temp_doc = top.child("temperature")
    assert temp_doc is not None
    temp_doc.refuse_unknown(("offset_V", "scale_degC_per_V"))
    temperature = TempCoeffs(
        scale_degC_per_V=temp_doc.number("scale_degC_per_V", required=True, nonzero=True),
        offset_V=temp_doc.number("offset_V", 0.0),
    )
    ranges: dict[str, Any] = {}
    rng = top.child("ranges", required=False)
    if rng is not None:
        rng.refuse_unknown(("accelerometer_g", "gyroscope_deg_s", "temperature_degC"))
        for key in ("accelerometer_g", "gyroscope_deg_s"):
            if rng.has(key):
                v = rng.number(key, required=True)
                if v <= 0.0:
                    raise rng.fail(key, f"{v:g}: a full scale must be > 0")
                ranges[key] = v
        if rng.has("temperature_degC"):
            lo, hi = rng.numbers("temperature_degC", 2, (0.0, 0.0))
            if not lo < hi:
                raise rng.fail("temperature_degC", f"[{lo:g}, {hi:g}]: low must be below high")
            ranges["temperature_degC"] = (lo, hi)
    return Calibration(
        ranges=ranges,
        g_m_s2=g_m_s2,
        accelerometer=accelerometer,
        gyroscope=gyroscope,
        temperature=temperature,
        source=source,
    )


def read_calibration(path: PathLike, display_name: str | None = None) -> Calibration:
    doc, name = load_json_object(path, display_name)
    return parse_calibration(doc, name)
