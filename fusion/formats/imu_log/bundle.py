"""Upload bundle of a timestamped IMU log: ``imulog.json`` + the files it names.

The counterpart of a DAQ run's ``run.json`` bundle (``fusion.pipeline.load_recording``). The
folder holds ``imulog.json`` and the files it names (docs/real-data.md, "Upload bundle")::

    {
      "format": "imu-log/1",
      "imu_file": "imu_1934.csv",
      "pos_file": "gnss_1934_sf.pos",
      "tag_file": "imu_1934.csv.tag",          (or "time_offset_s": <t_gps_s of tick 0>)
      "columns": {"ax": 0, "ay": 1, "az": 2, "gx": 3, "gy": 4, "gz": 5, "tick_ms": 6},
      "acc_unit": "g", "gyro_unit": "deg_s",
      "mounting_rpy_deg": [[180, 0, 180], [0, -6.79, 5.35]],
      "logger_delay_s": 0.125, "residual_offset": "estimate",
      "lever_arm_imu_m": [0, 0, -0.65], "lever_arm_antenna_m": [0, -0.05, -0.65],
      ... and any other key of ``fusion.formats.imu_log.ImuLogSpec``
    }

``read_imulog_bundle`` validates the document (every error an ``InputFormatError`` naming
``imulog.json`` and the field) and reads every file it names with the ``fusion.io`` readers
(their errors name the file and line); ``preprocess_imulog_bundle`` turns the bundle into a
``fusion.pipeline.Preprocessed`` without reading the files again.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fusion.errors import ConfigError, InputFormatError
from fusion.formats.imu_log.preprocess import load_imu_log_spec
from fusion.formats.imu_log.spec import ImuLogSpec
from fusion.io import ImuLog, PosSolution, TimeTag, read_imu_csv, read_pos, read_timetag
from fusion.io._json import load_json_object
from fusion.io.imu_csv import check_imu_range
from fusion.io.run import check_relative_name
from fusion.results import Preprocessed

__all__ = ["BUNDLE_FILE", "FORMAT", "ImuLogBundle", "preprocess_imulog_bundle",
           "read_imulog_bundle"]

BUNDLE_FILE = "imulog.json"
FORMAT = "imu-log/1"
_FILE_KEYS = ("imu_file", "pos_file", "tag_file")
Progress = Callable[[str, float], None]


@dataclass(frozen=True)
class ImuLogBundle:
    """A validated imulog.json with its files read (``folder`` is where they are)."""

    folder: Path
    spec: ImuLogSpec
    imu_file: str
    pos_file: str
    tag_file: str | None
    imu: ImuLog
    imu_bytes: bytes
    pos: PosSolution
    tag: TimeTag | None
    document: dict[str, Any]
    display_names: dict[str, str] = field(default_factory=dict)

    def shown(self, name: str) -> str:
        return self.display_names.get(name, name)


def named_file(folder: Path, doc: dict[str, Any], key: str, shown_json: str) -> str:
    """The file the metadata names under ``key``: relative, inside the folder, present."""
    v = doc[key]
    if not isinstance(v, str) or not v:
        raise InputFormatError(f"must be a file name, got {v!r}", file=shown_json, field=key)
    check_relative_name(v, source=shown_json, field_name=key)
    if not (folder / v).is_file():
        raise InputFormatError(f"names {v!r}, which is not among the recording's files",
                               file=shown_json, field=key)
    return v


def load_metadata(folder: Path, names: dict[str, str], metadata_file: str, fmt: str,
                  required: tuple[str, ...], what: str) -> tuple[dict[str, Any], str]:
    """The metadata document of an IMU-log bundle, its format tag and required keys checked;
    returns it and the name it is shown by in errors."""
    path = folder / metadata_file
    if not path.is_file():
        raise InputFormatError(f"{metadata_file} is missing: {what}'s metadata file is "
                               "required", file=metadata_file)
    doc, shown_json = load_json_object(path, names.get(metadata_file, metadata_file))
    if doc.get("format") != fmt:
        raise InputFormatError(f"must be {fmt!r}, got {doc.get('format')!r}", file=shown_json,
                               field="format")
    for key in required:
        if key not in doc:
            raise InputFormatError("required", file=shown_json, field=key)
    return doc, shown_json


def imu_log_spec(doc: dict[str, Any], shown_json: str, own_keys: tuple[str, ...]
                 ) -> ImuLogSpec:
    """The IMU-log settings of a bundle document (every key but ``own_keys``): exactly one
    time source (a tag file or time_offset_s)."""
    has_tag = doc.get("tag_file") is not None
    has_off = doc.get("time_offset_s") is not None
    if has_tag == has_off:
        raise InputFormatError("give exactly one of tag_file (an RTKLIB .tag of the IMU log) "
                               "and time_offset_s", file=shown_json,
                               field="tag_file" if has_off else "time_offset_s")
    if "time_source" in doc:
        raise InputFormatError("not a bundle key: tag_file or time_offset_s decides the time "
                               "source", file=shown_json, field="time_source")
    spec_doc = {k: v for k, v in doc.items() if k not in own_keys}
    spec_doc["time_source"] = "tag" if has_tag else "offset"
    try:
        return ImuLogSpec.from_dict(spec_doc)
    except ConfigError as exc:
        raise InputFormatError(exc.message, file=shown_json, field=exc.key) from None


@dataclass(frozen=True)
class ImuSide:
    """The IMU log of a bundle and its time tags, read and range-checked."""

    imu_file: str
    tag_file: str | None
    imu: ImuLog
    imu_bytes: bytes
    tag: TimeTag | None


def read_imu_side(folder: Path, doc: dict[str, Any], spec: ImuLogSpec, names: dict[str, str],
                  shown_json: str) -> ImuSide:
    """Read the IMU log (``imu_file``) and its ``tag_file`` with the bundle's settings (both
    names checked before either is read)."""
    imu_file = named_file(folder, doc, "imu_file", shown_json)
    tag_file = (named_file(folder, doc, "tag_file", shown_json)
                if doc.get("tag_file") is not None else None)
    imu_path = folder / imu_file
    imu = read_imu_csv(imu_path, columns=spec.columns, acc_unit=spec.acc_unit,
                       gyro_unit=spec.gyro_unit, delimiter=spec.delimiter,
                       has_header=spec.has_header, display_name=names.get(imu_file, imu_file))
    check_imu_range(imu, accelerometer_g=spec.sensor_range[0],
                    gyroscope_deg_s=spec.sensor_range[1], key=f"{shown_json} sensor_range")
    tag = None if tag_file is None else read_timetag(
        folder / tag_file, display_name=names.get(tag_file, tag_file))
    return ImuSide(imu_file, tag_file, imu, imu_path.read_bytes(), tag)


def read_imulog_bundle(folder: Path | str,
                       display_names: dict[str, str] | None = None) -> ImuLogBundle:
    """Read ``imulog.json`` and every file it names; errors name file, line and field."""
    folder = Path(folder)
    names = dict(display_names or {})
    doc, shown_json = load_metadata(folder, names, BUNDLE_FILE, FORMAT, ("imu_file", "pos_file"),
                                    "the IMU log")
    spec = imu_log_spec(doc, shown_json, ("format", *_FILE_KEYS))
    pos_file = named_file(folder, doc, "pos_file", shown_json)  # every name before any read
    side = read_imu_side(folder, doc, spec, names, shown_json)
    pos = read_pos(folder / pos_file, display_name=names.get(pos_file, pos_file))
    return ImuLogBundle(folder=folder, spec=spec, imu_file=side.imu_file, pos_file=pos_file,
                        tag_file=side.tag_file, imu=side.imu, imu_bytes=side.imu_bytes,
                        pos=pos, tag=side.tag, document=doc, display_names=names)


def preprocess_imulog_bundle(bundle: ImuLogBundle,
                             progress: Progress | None = None) -> Preprocessed:
    """Time sync, calibration and the GPS track of a bundle (``fusion.formats.imu_log``)."""
    if progress is not None:
        progress("sync", 0.05)
    pl: dict[str, Any] = {"imu": bundle.imu, "imu_bytes": bundle.imu_bytes, "pos": bundle.pos}
    if bundle.tag is not None:
        pl["tag"] = bundle.tag
    shown = {"imu": bundle.shown(bundle.imu_file), "pos": bundle.shown(bundle.pos_file)}
    if bundle.tag_file is not None:
        shown["tag"] = bundle.shown(bundle.tag_file)
    f = bundle.folder
    pre = load_imu_log_spec(
        bundle.spec, f / bundle.imu_file, f / bundle.pos_file,
        None if bundle.tag_file is None else f / bundle.tag_file,
        display_names=shown, preloaded=pl)
    pre.report["recording"]["bundle"] = {"file": bundle.shown(BUNDLE_FILE), "format": FORMAT,
                                         "spec": bundle.spec.to_dict()}
    if progress is not None:
        progress("done", 1.0)
    return pre
