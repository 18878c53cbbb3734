"""Recording formats as entries of one registry (``fusion.formats.registry``).

Each module below registers one format: ``daq_run`` (the paper's DAQ in volts, ``run.json``),
``imu_log`` (a timestamped IMU log with an RTKLIB solution, ``imulog.json``). The two calls
every user of the core needs::

    rec = load_recording(folder)     # the format found by its metadata file; errors name
                                     # file, line and field
    pre = preprocess(rec)            # -> fusion.results.Preprocessed, the same for every format
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from fusion.formats import daq_run as _daq_run  # noqa: F401  (registers)
from fusion.formats import imu_log as _imu_log  # noqa: F401  (registers)
from fusion.formats import nmea_log as _nmea_log  # noqa: F401  (registers)
from fusion.formats.registry import (
    FORMATS,
    FileRole,
    FormatEntry,
    MetadataField,
    Progress,
    by_metadata_file,
    detect,
    entry_for,
)
from fusion.results import Preprocessed

__all__ = ["FORMATS", "FileRole", "FormatEntry", "MetadataField", "by_metadata_file", "detect",
           "entry_for", "load_recording", "preprocess", "describe"]


def load_recording(folder: Path | str, display_names: dict[str, str] | None = None) -> Any:
    """Read a recording folder with the format its metadata file names."""
    folder = Path(folder)
    return detect(folder).load(folder, dict(display_names or {}))


def preprocess(rec: Any, progress: Progress | None = None) -> Preprocessed:
    """Sync, calibration and GPS tracks of a recording of any registered format."""
    return entry_for(rec).preprocess(rec, progress)


def describe() -> list[dict[str, Any]]:
    """Every registered format as JSON (what ``GET /api/v1/formats`` returns)."""
    return [e.to_dict() for e in FORMATS.values()]
