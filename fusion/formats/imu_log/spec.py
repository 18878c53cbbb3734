"""The settings of an IMU log (``imulog.json`` keys besides the file names): ``ImuLogSpec``."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from fusion.errors import ConfigError
from fusion.formats.registry import MetadataField
from fusion.io.imu_csv import COLUMN_KEYS, IMU_RANGE_ACC_G, IMU_RANGE_GYRO_DEG_S
from fusion.sensors.slopes import (
    PITCH_COMPENSATIONS,
)
from fusion.validation import config_number

FloatArray = npt.NDArray[np.float64]
G_M_S2 = 9.80665

# --------------------------------------------------------------------------- upload spec


_SPEC_KEYS = {
    "columns", "acc_unit", "gyro_unit", "delimiter", "has_header", "mounting_rpy_deg",
    "time_source", "time_offset_s", "logger_delay_s", "residual_offset", "offset_course_from",
    "tag_line_ends", "base_llh", "lever_arm_imu_m", "lever_arm_antenna_m", "gps_velocity",
    "pitch_compensation", "grade_every_s", "attitude_tau_s", "grade_causal", "platform",
    "sensor_range",
}
PLATFORMS = ("vehicle", "pedestrian")


@dataclass(frozen=True)
class ImuLogSpec:
    """The upload form of a timestamped IMU log (JSON-able; ``from_dict`` validates).

    columns        {"ax": 0, ..., "gz": 5, "tick_ms": 6} (0-based; tick_ms or time_s)
    acc_unit       "g" | "m_s2";  gyro_unit "deg_s" | "rad_s"
    mounting_rpy_deg  [[roll, pitch, yaw], ...] degrees, IMU axes -> body, applied in order
    time_source    "tag" (an RTKLIB .tag file comes with the log) | "offset"
    time_offset_s  GPS time of tick 0 in t_gps_s (time_source "offset")
    logger_delay_s the logger's known latency, subtracted
    residual_offset "estimate" (from the yaw rate) | a number of seconds (added) | 0
    offset_course_from "positions" | "velocity": the GPS course the estimate is taken against
    pitch_compensation "none" | "gps_grade" (f_x -= g sin(grade), grade from the GPS heights
                   of epochs grade_every_s apart) | "attitude" (roll and pitch from the three
                   gyros held to that grade with time constant attitude_tau_s; the specific
                   force is levelled: fusion.sensors.slopes)
    grade_causal   false (central grade, looks grade_every_s ahead) | true (the last interval's
                   grade, held: only epochs already received, as a real-time filter)
    platform       "vehicle" | "pedestrian" | null (detected from the speed profile and the
                   step-frequency energy: fusion.formats.imu_log.platform); the non-holonomic
                   constraint applies to vehicles only
    """

    columns: dict[str, int]
    acc_unit: str = "g"
    gyro_unit: str = "deg_s"
    delimiter: str | None = None
    has_header: bool = False
    mounting_rpy_deg: tuple[tuple[float, float, float], ...] = ()
    time_source: str = "tag"
    time_offset_s: float | None = None
    logger_delay_s: float = 0.0
    residual_offset: str | float = "estimate"
    offset_course_from: str = "positions"
    tag_line_ends: str = "auto"
    base_llh: tuple[float, float, float] | None = None
    lever_arm_imu_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    lever_arm_antenna_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gps_velocity: str = "solution"
    pitch_compensation: str = "attitude"
    grade_every_s: float = 4.0
    attitude_tau_s: float = 10.0
    grade_causal: bool = False
    platform: str | None = None
    # the IMU's full scales (accelerometer_g, gyroscope_deg_s): a sample beyond is refused
    sensor_range: tuple[float, float] = (IMU_RANGE_ACC_G, IMU_RANGE_GYRO_DEG_S)

    @staticmethod
    def _num(key: str, v: Any, lo: float = -math.inf, hi: float = math.inf) -> float:
        """A finite number in [lo, hi]: the configuration's one number rule."""
        return config_number(key, v, lo, hi, lo_open=False)

    @classmethod
    def _triple(cls, key: str, v: Any, lo: float = -math.inf, hi: float = math.inf,
                ) -> tuple[float, float, float]:
        if not isinstance(v, list | tuple) or len(v) != 3:
            raise ConfigError(key, f"must be a list of 3 numbers, got {v!r}")
        a, b, c = (cls._num(f"{key}[{i}]", x, lo, hi) for i, x in enumerate(v))
        return (a, b, c)

    @classmethod
    def _choice(cls, key: str, v: Any, allowed: Sequence[str]) -> str:
        if v not in allowed:
            raise ConfigError(key, f"must be one of {', '.join(map(repr, allowed))}, got {v!r}")
        return str(v)

    @classmethod
    def from_dict(cls, doc: Mapping[str, Any]) -> ImuLogSpec:
        if not isinstance(doc, Mapping):
            raise ConfigError("imu_log", "must be an object")
        unknown = sorted(set(doc) - _SPEC_KEYS)
        if unknown:
            raise ConfigError(unknown[0], f"unknown key; allowed: {', '.join(sorted(_SPEC_KEYS))}")
        if "columns" not in doc:
            raise ConfigError("columns", "required: which column holds what")
        cols = doc["columns"]
        if not isinstance(cols, Mapping) or not cols:
            raise ConfigError("columns", "must be an object of column key -> 0-based index")
        columns: dict[str, int] = {}
        for k, v in cols.items():
            if k not in COLUMN_KEYS:
                raise ConfigError(f"columns.{k}", f"unknown column; allowed: "
                                  f"{', '.join(COLUMN_KEYS)}")
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ConfigError(f"columns.{k}", f"must be an integer >= 0, got {v!r}")
            columns[k] = v
        for k in ("ax", "ay", "az", "gx", "gy", "gz"):
            if k not in columns:
                raise ConfigError(f"columns.{k}", "required")
        if "tick_ms" not in columns and "time_s" not in columns:
            raise ConfigError("columns.tick_ms", "declare tick_ms or time_s")
        if len(set(columns.values())) != len(columns):
            raise ConfigError("columns", "two keys share a column index")
        kw: dict[str, Any] = {"columns": columns}
        if "acc_unit" in doc:
            kw["acc_unit"] = cls._choice("acc_unit", doc["acc_unit"], ("g", "m_s2"))
        if "gyro_unit" in doc:
            kw["gyro_unit"] = cls._choice("gyro_unit", doc["gyro_unit"], ("deg_s", "rad_s"))
        if doc.get("delimiter") is not None:
            d = doc["delimiter"]
            if d not in (",", ";", "\t", " "):
                raise ConfigError("delimiter", f"must be ',', ';', tab or space, got {d!r}")
            kw["delimiter"] = d
        if "has_header" in doc:
            if not isinstance(doc["has_header"], bool):
                raise ConfigError("has_header", "must be true or false")
            kw["has_header"] = doc["has_header"]
        if "mounting_rpy_deg" in doc:
            m = doc["mounting_rpy_deg"]
            if not isinstance(m, list | tuple):
                raise ConfigError("mounting_rpy_deg", "must be a list of [roll, pitch, yaw]")
            kw["mounting_rpy_deg"] = tuple(
                cls._triple(f"mounting_rpy_deg[{i}]", r, -360.0, 360.0) for i, r in enumerate(m))
        ts = cls._choice("time_source", doc.get("time_source", "tag"), ("tag", "offset"))
        kw["time_source"] = ts
        if ts == "offset":
            if doc.get("time_offset_s") is None:
                raise ConfigError("time_offset_s", "required when time_source is 'offset'")
            kw["time_offset_s"] = cls._num("time_offset_s", doc["time_offset_s"])
        elif doc.get("time_offset_s") is not None:
            raise ConfigError("time_offset_s", "only with time_source 'offset'")
        if "logger_delay_s" in doc:
            kw["logger_delay_s"] = cls._num("logger_delay_s", doc["logger_delay_s"], -10.0, 10.0)
        if "residual_offset" in doc:
            r = doc["residual_offset"]
            kw["residual_offset"] = "estimate" if r == "estimate" else cls._num(
                "residual_offset", r, -10.0, 10.0)
        if "offset_course_from" in doc:
            kw["offset_course_from"] = cls._choice("offset_course_from",
                                                   doc["offset_course_from"],
                                                   ("positions", "velocity"))
        if "tag_line_ends" in doc:
            kw["tag_line_ends"] = cls._choice("tag_line_ends", doc["tag_line_ends"],
                                              ("auto", "crlf", "none"))
        if doc.get("base_llh") is not None:
            b = cls._triple("base_llh", doc["base_llh"])
            cls._num("base_llh[0]", b[0], -90.0, 90.0)
            cls._num("base_llh[1]", b[1], -180.0, 360.0)
            kw["base_llh"] = b
        for k in ("lever_arm_imu_m", "lever_arm_antenna_m"):
            if k in doc:
                kw[k] = cls._triple(k, doc[k], -100.0, 100.0)
        if "gps_velocity" in doc:
            kw["gps_velocity"] = cls._choice("gps_velocity", doc["gps_velocity"],
                                             ("solution", "positions"))
        if "pitch_compensation" in doc:
            kw["pitch_compensation"] = cls._choice("pitch_compensation",
                                                   doc["pitch_compensation"],
                                                   PITCH_COMPENSATIONS)
        if "grade_every_s" in doc:
            kw["grade_every_s"] = cls._num("grade_every_s", doc["grade_every_s"], 0.01, 60.0)
        if "grade_causal" in doc:
            if not isinstance(doc["grade_causal"], bool):
                raise ConfigError("grade_causal", f"must be true or false, got "
                                                  f"{doc['grade_causal']!r}")
            kw["grade_causal"] = doc["grade_causal"]
        if "attitude_tau_s" in doc:
            kw["attitude_tau_s"] = cls._num("attitude_tau_s", doc["attitude_tau_s"], 0.5, 3600.0)
        if doc.get("platform") is not None:
            kw["platform"] = cls._choice("platform", doc["platform"], PLATFORMS)
        if doc.get("sensor_range") is not None:
            kw["sensor_range"] = cls._sensor_range(doc["sensor_range"])
        return cls(**kw)

    @classmethod
    def _sensor_range(cls, v: Any) -> tuple[float, float]:
        if not isinstance(v, Mapping):
            raise ConfigError("sensor_range", "must be an object {accelerometer_g, "
                              f"gyroscope_deg_s}}, got {v!r}")
        unknown = sorted(set(v) - {"accelerometer_g", "gyroscope_deg_s"})
        if unknown:
            raise ConfigError(f"sensor_range.{unknown[0]}",
                              "unknown key; allowed: accelerometer_g, gyroscope_deg_s")
        acc = cls._num("sensor_range.accelerometer_g", v.get("accelerometer_g",
                                                             IMU_RANGE_ACC_G), 0.01, 1000.0)
        gyro = cls._num("sensor_range.gyroscope_deg_s", v.get("gyroscope_deg_s",
                                                              IMU_RANGE_GYRO_DEG_S), 0.01, 1e5)
        return (acc, gyro)

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["mounting_rpy_deg"] = [list(r) for r in self.mounting_rpy_deg]
        for k in ("base_llh", "lever_arm_imu_m", "lever_arm_antenna_m"):
            d[k] = list(d[k]) if d[k] is not None else None
        d["sensor_range"] = {"accelerometer_g": self.sensor_range[0],
                             "gyroscope_deg_s": self.sensor_range[1]}
        return d




#: the schema of imulog.json's settings, for forms and ``GET /api/v1/formats`` (``from_dict``
#: is the judge; these say what it accepts)
SPEC_FIELDS: tuple[MetadataField, ...] = (
    MetadataField("columns", "columns", "0-based column of each quantity: ax ay az gx gy gz "
                  "and tick_ms (device tick) or time_s", None, True,
                  choices=tuple(COLUMN_KEYS)),
    MetadataField("acc_unit", "choice", "unit of the accelerometer columns", "g",
                  choices=("g", "m_s2")),
    MetadataField("gyro_unit", "choice", "unit of the gyro columns", "deg_s",
                  choices=("deg_s", "rad_s")),
    MetadataField("delimiter", "choice", "column separator (null: detected)", None,
                  choices=(",", ";", "\t", " ")),
    MetadataField("has_header", "boolean", "the first line names the columns", False),
    MetadataField("mounting_rpy_deg", "rotations", "[[roll, pitch, yaw], ...] in degrees "
                  "from the IMU axes to the body (x forward, y right, z down), applied in order",
                  [], minimum=-360.0, maximum=360.0, unit="deg"),
    MetadataField("time_offset_s", "number", "GPS time (t_gps_s) of tick 0, when no tag_file "
                  "is given", None, unit="s"),
    MetadataField("logger_delay_s", "number", "the logger's known latency, subtracted", 0.0,
                  minimum=-10.0, maximum=10.0, unit="s"),
    MetadataField("residual_offset", "number_or_estimate", "'estimate' (from the yaw rate vs "
                  "the GPS course) or seconds added", "estimate", minimum=-10.0, maximum=10.0,
                  unit="s"),
    MetadataField("offset_course_from", "choice", "the GPS course the residual offset is "
                  "estimated against", "positions", choices=("positions", "velocity")),
    MetadataField("tag_line_ends", "choice", "line ends the .tag byte counts assume", "auto",
                  choices=("auto", "crlf", "none")),
    MetadataField("base_llh", "vector3", "origin of the local NED frame [lat_deg, lon_deg, "
                  "h_m] (null: the first GPS fix)", None),
    MetadataField("lever_arm_imu_m", "vector3", "IMU position in the body frame from the "
                  "system origin (forward, right, down)", [0.0, 0.0, 0.0], minimum=-100.0,
                  maximum=100.0, unit="m"),
    MetadataField("lever_arm_antenna_m", "vector3", "GNSS antenna position in the body frame "
                  "from the system origin", [0.0, 0.0, 0.0], minimum=-100.0, maximum=100.0,
                  unit="m"),
    MetadataField("gps_velocity", "choice", "GPS velocity from the solution's columns or "
                  "from the positions", "solution", choices=("solution", "positions")),
    MetadataField("pitch_compensation", "choice", "how slopes are removed from the specific "
                  "force", "attitude", choices=tuple(PITCH_COMPENSATIONS)),
    MetadataField("grade_every_s", "number", "spacing of the GPS epochs the grade is taken "
                  "from", 4.0, minimum=0.01, maximum=60.0, unit="s"),
    MetadataField("attitude_tau_s", "number", "time constant holding roll/pitch to the GPS "
                  "grade and gravity (a hand-held IMU: long, the gyros alone)", 10.0,
                  minimum=0.5, maximum=3600.0, unit="s"),
    MetadataField("grade_causal", "boolean", "grade from received epochs only (real time)",
                  False),
    MetadataField("platform", "choice", "what carries the IMU: vehicle (non-holonomic "
                  "constraint) or pedestrian (none); null: detected from the speed profile and "
                  "the step frequency", None, choices=PLATFORMS),
    MetadataField("sensor_range", "object", "the IMU's full scales {accelerometer_g, "
                  "gyroscope_deg_s}: a sample beyond is refused naming its line and column",
                  {"accelerometer_g": IMU_RANGE_ACC_G, "gyroscope_deg_s": IMU_RANGE_GYRO_DEG_S}),
)
