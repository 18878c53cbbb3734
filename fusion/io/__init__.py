"""Readers of the field-run formats (docs/formats.md, docs/real-data.md),
and of NMEA 0183 GNSS logs (``read_nmea``: the same ``PosSolution`` as an RTKLIB ``.pos``).

Each reader takes a path and ``display_name`` (the file's name as the user knows it, used in
errors instead of the stored path), returns a frozen dataclass of numpy arrays (read-only),
and raises ``fusion.errors.InputFormatError`` naming file, line or epoch, and field.
"""

from fusion.io.calibration import (
    AccelCoeffs,
    Calibration,
    GyroCoeffs,
    TempCoeffs,
    parse_calibration,
    read_calibration,
)
from fusion.io.daq import REQUIRED_CHANNELS, STANDARD_CHANNELS, DaqRecord, read_daq
from fusion.io.imu_csv import ImuLog, read_imu_csv
from fusion.io.nmea import NmeaLog, read_nmea
from fusion.io.pos import PosSolution, read_pos
from fusion.io.run import RunMeta, parse_run, read_run
from fusion.io.timetag import TimeTag, read_timetag
from fusion.io.truth import Truth, read_truth_csv

__all__ = [
    "REQUIRED_CHANNELS",
    "STANDARD_CHANNELS",
    "AccelCoeffs",
    "Calibration",
    "DaqRecord",
    "GyroCoeffs",
    "ImuLog",
    "NmeaLog",
    "PosSolution",
    "RunMeta",
    "TempCoeffs",
    "TimeTag",
    "Truth",
    "parse_calibration",
    "parse_run",
    "read_calibration",
    "read_daq",
    "read_imu_csv",
    "read_nmea",
    "read_pos",
    "read_run",
    "read_timetag",
    "read_truth_csv",
]
