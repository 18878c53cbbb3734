"""A timestamped IMU log whose GNSS is an NMEA 0183 log: ``imulog-nmea.json`` + its files.

The imu-log format (``fusion.formats.imu_log``) with the RTKLIB ``.pos`` replaced by the
receiver's own NMEA output (GGA + RMC, optionally GST, VTG, ZDA, HDT/THS; read by
``fusion.io.read_nmea``). Every setting is the imu-log's (``ImuLogSpec``: columns, units,
mounting, time source, offsets, lever arms, slopes) and the preprocessing is its
``load_imu_log_recording`` with the NMEA solution preloaded, so both formats give the same
``Preprocessed`` for the same data::

    {
      "format": "imu-log-nmea/1",
      "imu_file": "imu.csv",
      "nmea_file": "gnss.nmea",
      "tag_file": "imu.csv.tag",            (or "time_offset_s": <t_gps_s of tick 0>)
      "nmea_strict": false,                 (true: the first corrupt NMEA line is an error)
      "columns": {...}, ... any other key of fusion.formats.imu_log.ImuLogSpec
    }
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fusion.errors import ConfigError, InputFormatError
from fusion.formats.imu_log.preprocess import load_imu_log_spec
from fusion.formats.imu_log.spec import SPEC_FIELDS, ImuLogSpec
from fusion.formats.registry import FileRole, FormatEntry, MetadataField, register
from fusion.io import ImuLog, NmeaLog, TimeTag, read_imu_csv, read_nmea, read_timetag
from fusion.io._json import load_json_object
from fusion.io.imu_csv import check_imu_range
from fusion.io.run import check_relative_name
from fusion.results import Preprocessed

__all__ = ["BUNDLE_FILE", "ENTRY", "FORMAT", "NmeaImuLogBundle", "preprocess_nmea_bundle",
           "read_nmea_bundle"]

BUNDLE_FILE = "imulog-nmea.json"
FORMAT = "imu-log-nmea/1"
_FILE_KEYS = ("imu_file", "nmea_file", "tag_file")
_OWN_KEYS = ("format", *_FILE_KEYS, "nmea_strict")
Progress = Callable[[str, float], None]


@dataclass(frozen=True)
class NmeaImuLogBundle:
    """A validated imulog-nmea.json with its files read (``folder`` is where they are)."""

    folder: Path
    spec: ImuLogSpec
    imu_file: str
    nmea_file: str
    tag_file: str | None
    imu: ImuLog
    imu_bytes: bytes
    nmea: NmeaLog
    tag: TimeTag | None
    document: dict[str, Any]
    display_names: dict[str, str] = field(default_factory=dict)

    def shown(self, name: str) -> str:
        return self.display_names.get(name, name)


def _named_file(folder: Path, doc: dict[str, Any], key: str, shown_json: str) -> str:
    v = doc[key]
    if not isinstance(v, str) or not v:
        raise InputFormatError(f"must be a file name, got {v!r}", file=shown_json, field=key)
    check_relative_name(v, source=shown_json, field_name=key)
    if not (folder / v).is_file():
        raise InputFormatError(f"names {v!r}, which is not among the recording's files",
                               file=shown_json, field=key)
    return v


def read_nmea_bundle(folder: Path | str,
                     display_names: dict[str, str] | None = None) -> NmeaImuLogBundle:
    """Read ``imulog-nmea.json`` and every file it names; errors name file, line and field."""
    folder = Path(folder)
    names = dict(display_names or {})
    path = folder / BUNDLE_FILE
    if not path.is_file():
        raise InputFormatError(f"{BUNDLE_FILE} is missing: the NMEA IMU log's metadata file is "
                               "required", file=BUNDLE_FILE)
    doc, shown_json = load_json_object(path, names.get(BUNDLE_FILE, BUNDLE_FILE))
    if doc.get("format") != FORMAT:
        raise InputFormatError(f"must be {FORMAT!r}, got {doc.get('format')!r}",
                               file=shown_json, field="format")
    for key in ("imu_file", "nmea_file"):
        if key not in doc:
            raise InputFormatError("required", file=shown_json, field=key)
    if "pos_file" in doc:
        raise InputFormatError(f"not a key of {FORMAT}: the GNSS file is nmea_file (an RTKLIB "
                               ".pos belongs in imulog.json, format imu-log/1)",
                               file=shown_json, field="pos_file")
    strict = doc.get("nmea_strict", False)
    if not isinstance(strict, bool):
        raise InputFormatError(f"must be true or false, got {strict!r}", file=shown_json,
                               field="nmea_strict")
    has_tag = doc.get("tag_file") is not None
    has_off = doc.get("time_offset_s") is not None
    if has_tag == has_off:
        raise InputFormatError("give exactly one of tag_file (an RTKLIB .tag of the IMU log) "
                               "and time_offset_s", file=shown_json,
                               field="tag_file" if has_off else "time_offset_s")
    if "time_source" in doc:
        raise InputFormatError("not a bundle key: tag_file or time_offset_s decides the time "
                               "source", file=shown_json, field="time_source")
    spec_doc = {k: v for k, v in doc.items() if k not in _OWN_KEYS}
    spec_doc["time_source"] = "tag" if has_tag else "offset"
    try:
        spec = ImuLogSpec.from_dict(spec_doc)
    except ConfigError as exc:
        raise InputFormatError(exc.message, file=shown_json, field=exc.key) from None
    imu_file = _named_file(folder, doc, "imu_file", shown_json)
    nmea_file = _named_file(folder, doc, "nmea_file", shown_json)
    tag_file = _named_file(folder, doc, "tag_file", shown_json) if has_tag else None
    imu_path = folder / imu_file
    imu = read_imu_csv(imu_path, columns=spec.columns, acc_unit=spec.acc_unit,
                       gyro_unit=spec.gyro_unit, delimiter=spec.delimiter,
                       has_header=spec.has_header, display_name=names.get(imu_file, imu_file))
    check_imu_range(imu, accelerometer_g=spec.sensor_range[0],
                    gyroscope_deg_s=spec.sensor_range[1], key=f"{shown_json} sensor_range")
    nmea = read_nmea(folder / nmea_file, display_name=names.get(nmea_file, nmea_file),
                     strict=strict)
    tag = None if tag_file is None else read_timetag(
        folder / tag_file, display_name=names.get(tag_file, tag_file))
    return NmeaImuLogBundle(folder=folder, spec=spec, imu_file=imu_file, nmea_file=nmea_file,
                            tag_file=tag_file, imu=imu, imu_bytes=imu_path.read_bytes(),
                            nmea=nmea, tag=tag, document=doc, display_names=names)


def preprocess_nmea_bundle(bundle: NmeaImuLogBundle,
                           progress: Progress | None = None) -> Preprocessed:
    """The imu-log preprocessing (``load_imu_log_spec``) on the NMEA solution, unread again."""
    if progress is not None:
        progress("sync", 0.05)
    pl: dict[str, Any] = {"imu": bundle.imu, "imu_bytes": bundle.imu_bytes,
                          "pos": bundle.nmea.solution}
    shown = {"imu": bundle.shown(bundle.imu_file), "pos": bundle.shown(bundle.nmea_file)}
    if bundle.tag is not None and bundle.tag_file is not None:
        pl["tag"] = bundle.tag
        shown["tag"] = bundle.shown(bundle.tag_file)
    f = bundle.folder
    pre = load_imu_log_spec(
        bundle.spec, f / bundle.imu_file, f / bundle.nmea_file,
        None if bundle.tag_file is None else f / bundle.tag_file,
        display_names=shown, preloaded=pl)
    rec = pre.report["recording"]
    rec.pop("pos_file", None)
    rec["nmea_file"] = bundle.shown(bundle.nmea_file)
    rec["bundle"] = {"file": bundle.shown(BUNDLE_FILE), "format": FORMAT,
                     "spec": bundle.spec.to_dict()}
    gps = pre.report["gps"]["carrier_phase"]
    gps["source"] = ("single-antenna NMEA 0183 log (GGA fix quality -> RTKLIB Q; RTK fixed and "
                     "float under the key 'carrier_phase')")
    gps["nmea"] = bundle.nmea.to_dict()
    pre.report.setdefault("notes", []).extend(f"{bundle.shown(bundle.nmea_file)}: {n}"
                                              for n in bundle.nmea.notes)
    if progress is not None:
        progress("done", 1.0)
    return pre


ENTRY = register(FormatEntry(
    name="imu-log-nmea",
    title="Timestamped IMU log + NMEA 0183 GNSS log",
    description=("The imu-log format with the receiver's NMEA output instead of an RTKLIB "
                 ".pos: GGA (position, fix quality, height) and RMC (date, speed, course), "
                 "optionally GST (sigmas), VTG, ZDA and HDT/THS (heading); checksums verified, "
                 "isolated corrupt lines skipped and counted."),
    metadata_file=BUNDLE_FILE,
    format_tag=FORMAT,
    roles=(
        FileRole("imu_file", "IMU log (CSV: the columns declared in 'columns')", True,
                 (".csv", ".txt")),
        FileRole("nmea_file", "NMEA 0183 log of the GNSS antenna (GGA + RMC sentences)", True,
                 (".nmea", ".txt", ".log")),
        FileRole("tag_file", "RTKLIB time tags of the IMU log (.tag); or give time_offset_s",
                 False, (".tag",)),
    ),
    fields=(*SPEC_FIELDS,
            MetadataField("nmea_strict", "boolean", "refuse the NMEA log at its first corrupt "
                          "line (default: isolated corrupt lines are skipped and counted)",
                          False)),
    load=read_nmea_bundle,
    preprocess=preprocess_nmea_bundle,
    recording_type=NmeaImuLogBundle,
))
