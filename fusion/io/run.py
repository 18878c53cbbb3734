"""``run.json`` reader (``"format": "field-run/1"``, docs/formats.md).

File names are relative to the folder of run.json; absolute names and '..' escapes are
refused. Unknown top-level keys are refused (a misspelt optional key would otherwise be
silently ignored) except free text under ``note``, ``comment``, ``description`` and keys
starting with ``x_``.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path, PurePosixPath, PureWindowsPath
from typing import Any

from fusion.errors import InputFormatError
from fusion.io._common import PathLike
from fusion.io._json import Doc, load_json_object
from fusion.io.daq import DAQ_ENCODINGS, DAQ_RANGE_V, STANDARD_CHANNELS, check_channels
from fusion.timing.timebase import GPS_EPOCH

FORMAT = "field-run/1"
GPS_KINDS = ("carrier_phase", "pseudorange")
ANTENNAS = ("antenna_1", "antenna_2")
_KEYS = (
    "format",
    "sample_rate_hz",
    "daq_file",
    "daq_encoding",
    "daq_channels",
    "calibration_file",
    "gps_files",
    "marker_utc",
    "base_llh",
    "antenna_baseline_m",
    "antenna_1_to_2_azimuth_in_body_deg",
    "imu_at_baseline_centre",
    "daq_range_v",
)
_FREE_KEYS = ("note", "comment", "description")
_MARKER_RE = re.compile(r"\d{4}-\d{2}-\d{2}T\d{2}:\d{2}:\d{2}(Z|\+00:00)")


def check_relative_name(name: str, *, source: str, field_name: str | None) -> str:
    """A file name relative to the run folder: no absolute path, drive, or '..' escape."""
    if not name.strip() or "\x00" in name:
        raise InputFormatError(f"invalid file name {name!r}", file=source, field=field_name)
    posix, win = PurePosixPath(name), PureWindowsPath(name)
    if posix.is_absolute() or win.is_absolute() or win.drive or name.startswith(("/", "\\")):
        raise InputFormatError(
            f"file name {name!r} must be relative to the run folder, not absolute",
            file=source,
            field=field_name,
        )
    if ".." in re.split(r"[\\/]", name):
        raise InputFormatError(
            f"file name {name!r} must stay inside the run folder (no '..')",
            file=source,
            field=field_name,
        )
    return name


@dataclass(frozen=True)
class RunMeta:
    sample_rate_hz: float
    daq_file: str
    daq_encoding: str
    daq_channels: tuple[str, ...]
    calibration_file: str
    gps_files: dict[str, dict[str, str]]
    marker_utc: datetime
    base_llh: tuple[float, float, float]
    antenna_baseline_m: float | None
    antenna_1_to_2_azimuth_in_body_deg: float
    imu_at_baseline_centre: bool
    root: Path
    source: str = "run.json"
    extra: dict[str, Any] = field(default_factory=dict)
    daq_range_v: tuple[float, float] = DAQ_RANGE_V  # the DAQ's input range [lo, hi] V

    @property
    def two_antennas(self) -> bool:
        return any("antenna_2" in files for files in self.gps_files.values())

    def path(self, name: str) -> Path:
        """The file ``name`` of this run, inside ``root``."""
        check_relative_name(name, source=self.source, field_name=None)
        return self.root / name

    def files(self) -> dict[str, str]:
        """Every file the run names, by dotted key (daq_file, gps_files.carrier_phase.antenna_1)."""
        out = {"daq_file": self.daq_file, "calibration_file": self.calibration_file}
        for kind, files in self.gps_files.items():
            for antenna, name in files.items():
                out[f"gps_files.{kind}.{antenna}"] = name
        return out

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe form, the run.json keys plus ``root``."""
        return {
            "format": FORMAT,
            "sample_rate_hz": self.sample_rate_hz,
            "daq_file": self.daq_file,
            "daq_encoding": self.daq_encoding,
            "daq_channels": list(self.daq_channels),
            "calibration_file": self.calibration_file,
            "gps_files": {k: dict(v) for k, v in self.gps_files.items()},
            "marker_utc": self.marker_utc.strftime("%Y-%m-%dT%H:%M:%SZ"),
            "base_llh": list(self.base_llh),
            "antenna_baseline_m": self.antenna_baseline_m,
            "antenna_1_to_2_azimuth_in_body_deg": self.antenna_1_to_2_azimuth_in_body_deg,
            "imu_at_baseline_centre": self.imu_at_baseline_centre,
            "daq_range_v": list(self.daq_range_v),
            "root": str(self.root),
            **self.extra,
        }


def _marker(d: Doc) -> datetime:
    text = d.string("marker_utc")
    if _MARKER_RE.fullmatch(text) is None:
        raise d.fail(
            "marker_utc",
            f"{text!r} is not an ISO 8601 UTC time to the whole second (yyyy-mm-ddThh:mm:ssZ)",
        )
    try:
        marker = datetime.fromisoformat(text.replace("Z", "+00:00")).astimezone(UTC)
    except ValueError as exc:
        raise d.fail("marker_utc", f"{text!r}: {exc}") from None
    if marker < GPS_EPOCH:
        raise d.fail("marker_utc", f"{text} is before the GPS epoch 1980-01-06")
    return marker


def _base_llh(d: Doc) -> tuple[float, float, float]:
    value = d.obj.get("base_llh")
    if not isinstance(value, list) or len(value) != 3:
        raise d.fail("base_llh", f"expected [lat_deg, lon_deg, h_m], found {value!r}")
    lat, lon, h = (d.check_number(f"base_llh[{i}]", v) for i, v in enumerate(value))
    for i, (v, lo, hi, what) in enumerate(
        (
            (lat, -90, 90, "latitude deg"),
            (lon, -180, 180, "longitude deg"),
            (h, -500, 10000, "height m"),
        )
    ):
        if not lo <= v <= hi:
            raise d.fail(f"base_llh[{i}]", f"{what} {v} outside [{lo}, {hi}]")
    return lat, lon, h


def _daq_range(d: Doc) -> tuple[float, float]:
    value = d.obj.get("daq_range_v", list(DAQ_RANGE_V))
    if not isinstance(value, list) or len(value) != 2:
        raise d.fail("daq_range_v", f"expected [low_V, high_V], found {value!r}")
    lo, hi = (d.check_number(f"daq_range_v[{i}]", v) for i, v in enumerate(value))
    if not lo < hi:
        raise d.fail("daq_range_v", f"low {lo:g} V must be below high {hi:g} V")
    if max(abs(lo), abs(hi)) > 1000.0:
        raise d.fail("daq_range_v", f"[{lo:g}, {hi:g}] V: not a DAQ input range (|V| <= 1000)")
    return lo, hi


def _gps_files(d: Doc) -> dict[str, dict[str, str]]:
    g = d.child("gps_files")
    assert g is not None
    g.refuse_unknown(GPS_KINDS)
    out: dict[str, dict[str, str]] = {}
    for kind in GPS_KINDS:
        k = g.child(kind, required=False)
        if k is None:
            continue
        k.refuse_unknown(ANTENNAS)
        files = {"antenna_1": k.string("antenna_1")}
        if k.has("antenna_2"):
            files["antenna_2"] = k.string("antenna_2")
        for antenna, name in files.items():
            check_relative_name(name, source=d.source, field_name=k.key(antenna))
        out[kind] = files
    if not out:
        raise d.fail("gps_files", f"needs at least one of {', '.join(GPS_KINDS)}")
    return out


def parse_run(doc: dict[str, Any], source: str, root: Path) -> RunMeta:
    """Validate a decoded run.json; ``source`` names it in errors, ``root`` is its folder."""
    d = Doc(doc, source)
    d.check_format(FORMAT)
    extra = {k: v for k, v in doc.items() if k in _FREE_KEYS or k.startswith("x_")}
    d.refuse_unknown([*_KEYS, *extra])

    rate = d.number("sample_rate_hz", required=True)
    if not 0.0 < rate <= 10_000.0:
        raise d.fail("sample_rate_hz", f"{rate} Hz outside (0, 10000]")
    encoding = d.string("daq_encoding")
    if encoding not in DAQ_ENCODINGS:
        raise d.fail("daq_encoding", f"{encoding!r} is not one of {', '.join(DAQ_ENCODINGS)}")
    channels = doc.get("daq_channels", list(STANDARD_CHANNELS))
    if not isinstance(channels, list):
        raise d.fail("daq_channels", f"expected a list of channel names, found {channels!r}")
    names = {
        key: check_relative_name(d.string(key), source=source, field_name=key)
        for key in ("daq_file", "calibration_file")
    }
    gps_files = _gps_files(d)
    two = any("antenna_2" in f for f in gps_files.values())
    baseline: float | None = None
    if two or d.has("antenna_baseline_m"):
        baseline = d.number("antenna_baseline_m", required=True)
        if baseline <= 0.0:
            raise d.fail("antenna_baseline_m", f"{baseline} m must be > 0")
    azimuth = d.number("antenna_1_to_2_azimuth_in_body_deg", 0.0)
    if not math.isfinite(azimuth):  # pragma: no cover - check_number refuses already
        raise d.fail("antenna_1_to_2_azimuth_in_body_deg", "not finite")
    return RunMeta(
        sample_rate_hz=rate,
        daq_file=names["daq_file"],
        daq_encoding=encoding,
        daq_channels=check_channels(channels, source),
        calibration_file=names["calibration_file"],
        gps_files=gps_files,
        marker_utc=_marker(d),
        base_llh=_base_llh(d),
        antenna_baseline_m=baseline,
        antenna_1_to_2_azimuth_in_body_deg=azimuth,
        imu_at_baseline_centre=d.boolean("imu_at_baseline_centre", True),
        root=Path(root),
        source=source,
        extra=extra,
        daq_range_v=_daq_range(d),
    )


def read_run(path: PathLike, display_name: str | None = None) -> RunMeta:
    doc, name = load_json_object(path, display_name)
    return parse_run(doc, name, Path(path).parent)
