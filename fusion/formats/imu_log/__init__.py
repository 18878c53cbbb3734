"""The timestamped IMU log: ``imulog.json`` + an IMU CSV in physical units + an RTKLIB ``.pos``
of one antenna (+ optionally the RTKLIB ``.tag`` of the IMU log), docs/real-data.md.

``bundle`` reads and validates the folder, ``spec`` holds the settings (``ImuLogSpec``),
``preprocess`` builds the ``fusion.results.Preprocessed`` (mounting, tick -> GPS time, rest
phase and biases, slopes, the GPS track at the IMU).
"""

from __future__ import annotations

from fusion.formats.imu_log.bundle import (
    BUNDLE_FILE,
    FORMAT,
    ImuLogBundle,
    preprocess_imulog_bundle,
    read_imulog_bundle,
)
from fusion.formats.imu_log.preprocess import load_imu_log_recording, load_imu_log_spec
from fusion.formats.imu_log.spec import SPEC_FIELDS, ImuLogSpec
from fusion.formats.registry import FileRole, FormatEntry, register

__all__ = ["BUNDLE_FILE", "ENTRY", "FORMAT", "ImuLogBundle", "ImuLogSpec",
           "load_imu_log_recording", "load_imu_log_spec", "preprocess_imulog_bundle",
           "read_imulog_bundle"]

ENTRY = register(FormatEntry(
    name="imu-log",
    title="Timestamped IMU log + RTKLIB solution",
    description=("An IMU log in physical units (g or m/s^2, deg/s or rad/s) with a device tick, "
                 "put on GPS time by the RTKLIB .tag of the log or a constant offset, and a "
                 "single-antenna RTKLIB .pos solution (RTK fixes are the carrier-phase track)."),
    metadata_file=BUNDLE_FILE,
    format_tag=FORMAT,
    roles=(
        FileRole("imu_file", "IMU log (CSV: the columns declared in 'columns')", True,
                 (".csv", ".txt")),
        FileRole("pos_file", "RTKLIB solution of the GNSS antenna (.pos)", True, (".pos",)),
        FileRole("tag_file", "RTKLIB time tags of the IMU log (.tag); or give time_offset_s",
                 False, (".tag",)),
    ),
    fields=SPEC_FIELDS,
    load=read_imulog_bundle,
    preprocess=preprocess_imulog_bundle,
    recording_type=ImuLogBundle,
))
