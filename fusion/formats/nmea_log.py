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

from fusion.errors import InputFormatError
from fusion.formats.imu_log.bundle import imu_log_spec, load_metadata, named_file, read_imu_side
from fusion.formats.imu_log.preprocess import load_imu_log_spec
from fusion.formats.imu_log.spec import SPEC_FIELDS, ImuLogSpec
from fusion.formats.registry import FileRole, FormatEntry, MetadataField, register
from fusion.io import ImuLog, NmeaLog, TimeTag, read_nmea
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


def read_nmea_bundle(folder: Path | str,
                     display_names: dict[str, str] | None = None) -> NmeaImuLogBundle:
    """Read ``imulog-nmea.json`` and every file it names; errors name file, line and field."""
    folder = Path(folder)
    names = dict(display_names or {})
    doc, shown_json = load_metadata(folder, names, BUNDLE_FILE, FORMAT,
                                    ("imu_file", "nmea_file"), "the NMEA IMU log")
    if "pos_file" in doc:
        raise InputFormatError(f"not a key of {FORMAT}: the GNSS file is nmea_file (an RTKLIB "
                               ".pos belongs in imulog.json, format imu-log/1)",
                               file=shown_json, field="pos_file")
    strict = doc.get("nmea_strict", False)
    if not isinstance(strict, bool):
        raise InputFormatError(f"must be true or false, got {strict!r}", file=shown_json,
                               field="nmea_strict")
    spec = imu_log_spec(doc, shown_json, _OWN_KEYS)
    nmea_file = named_file(folder, doc, "nmea_file", shown_json)  # every name before any read
    side = read_imu_side(folder, doc, spec, names, shown_json)
    nmea = read_nmea(folder / nmea_file, display_name=names.get(nmea_file, nmea_file),
                     strict=strict)
    return NmeaImuLogBundle(folder=folder, spec=spec, imu_file=side.imu_file,
                            nmea_file=nmea_file, tag_file=side.tag_file, imu=side.imu,
                            imu_bytes=side.imu_bytes, nmea=nmea, tag=side.tag, document=doc,
                            display_names=names)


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
