"""The paper's DAQ run: ``run.json`` + the DAQ file in volts + ``calibration.json`` + DGPS
``.pos`` files of one or two antennas (docs/formats.md) -> ``Preprocessed``.

Preprocessing: PPS/marker time sync (``fusion.timing.timesync``), calibration with turn-on
biases from the rest phase (``fusion.sensors.calibration``), and the GPS tracks
(``fusion.gnss.track``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from fusion import __version__
from fusion.errors import InputFormatError, ProcessingError
from fusion.formats.registry import FileRole, FormatEntry, MetadataField, register
from fusion.gnss.track import (
    GpsTrack,
    single_antenna_track,
    two_antenna_track,
)
from fusion.io import (
    Calibration,
    DaqRecord,
    PosSolution,
    RunMeta,
    read_calibration,
    read_daq,
    read_pos,
    read_run,
)
from fusion.io.daq import (
    DAQ_ENCODINGS,
    DAQ_RANGE_V,
    STANDARD_CHANNELS,
    check_daq_range,
    check_range,
)
from fusion.io.run import FORMAT, check_relative_name
from fusion.results import Preprocessed, noop_progress, track_series
from fusion.sensors.calibration import GnssMotion, calibrate_imu, gnss_motion_of_solution
from fusion.sensors.calibration import temperature_degC as sensor_temperature_degC
from fusion.timing.timebase import t_gps_s_to_week_sow
from fusion.timing.timesync import synchronise

FloatArray = npt.NDArray[np.float64]
Progress = Callable[[str, float], None]

METADATA_FILE = "run.json"
IMU_CHANNELS = ("acc_x", "acc_y", "acc_z", "gyro_x", "gyro_y", "gyro_z", "temperature")




# an electronic temperature sensor's usual range (military / automotive grade parts); a
# narrower one is declared in calibration.json "ranges.temperature_degC"
TEMPERATURE_RANGE_DEGC: tuple[float, float] = (-55.0, 125.0)
# calibrated values may exceed a declared full scale by this fraction (scale-factor and
# turn-on bias errors of the calibration) before they are refused
SENSOR_RANGE_MARGIN = 0.05


def check_temperature_range(daq: DaqRecord, cal: Calibration) -> None:
    """The temperature channel, through its calibration, within what the sensor can read."""
    if "temperature" not in daq.channels:
        return
    lo, hi = cal.ranges.get("temperature_degC", TEMPERATURE_RANGE_DEGC)
    key = ("calibration.json ranges.temperature_degC" if "temperature_degC" in cal.ranges
           else "the default range of a temperature sensor; declare another in "
           "calibration.json ranges.temperature_degC")
    check_range(daq, daq.source, sensor_temperature_degC(daq.channel("temperature"), cal), lo, hi,
                channel="temperature", unit="degC", what="what the sensor can read", key=key)


def check_sensor_ranges(daq: DaqRecord, cal: Calibration, f_g: FloatArray,
                        omega_deg_s: FloatArray) -> None:
    """Calibrated accelerometer (g) and gyro (deg/s) samples within the sensors' full scales
    declared in calibration.json ``ranges`` (+ ``SENSOR_RANGE_MARGIN``); not checked when
    not declared (the DAQ range still is)."""
    for key, values, prefix, unit in (("accelerometer_g", f_g, "acc", "g"),
                                      ("gyroscope_deg_s", omega_deg_s, "gyro", "deg/s")):
        if key not in cal.ranges:
            continue
        fs = float(cal.ranges[key]) * (1.0 + SENSOR_RANGE_MARGIN)
        for j, ax in enumerate("xyz"):
            ch = f"{prefix}_{ax}"
            if ch not in daq.channels:
                continue
            v = np.nan_to_num(values[:, j], nan=0.0)
            check_range(daq, daq.source, v, -fs, fs, channel=ch, unit=unit,
                        what="what the sensor can output",
                        key=f"calibration.json ranges.{key} {cal.ranges[key]:g} "
                        f"+ {SENSOR_RANGE_MARGIN:.0%}")


@dataclass(frozen=True)
class Recording:
    run: RunMeta
    daq: DaqRecord
    calibration: Calibration
    gps: dict[str, dict[str, PosSolution]]  # kind -> antenna_1/antenna_2 -> solution
    display_names: dict[str, str] = field(default_factory=dict)


def _named(
    run_dir: Path, name: str, display_names: dict[str, str], field_: str
) -> tuple[Path, str]:
    check_relative_name(name, source="run.json", field_name=field_)
    p = run_dir / name
    if not p.is_file():
        raise InputFormatError(f"names {name!r}, which is not among the recording's files",
                               file="run.json", field=field_)
    return p, display_names.get(name, name)


def load_run(run_dir: Path | str, display_names: dict[str, str] | None = None) -> Recording:
    """Read ``run.json`` and every file it names; every format error names file, line and field.
    """
    run_dir = Path(run_dir)
    names = dict(display_names or {})
    run_path = run_dir / METADATA_FILE
    if not run_path.is_file():
        raise InputFormatError("run.json is missing: the DAQ run's metadata file is required",
                               file=METADATA_FILE)
    run = read_run(run_path, display_name=names.get("run.json", "run.json"))
    p, shown = _named(run_dir, run.daq_file, names, "daq_file")
    daq = read_daq(p, encoding=run.daq_encoding, channels=run.daq_channels, display_name=shown)
    check_daq_range(daq, run.daq_range_v, shown)
    p, shown = _named(run_dir, run.calibration_file, names, "calibration_file")
    cal = read_calibration(p, display_name=shown)
    check_temperature_range(daq, cal)
    gps: dict[str, dict[str, PosSolution]] = {}
    for kind, ants in run.gps_files.items():
        gps[kind] = {}
        for ant, fname in ants.items():
            p, shown = _named(run_dir, fname, names, f"gps_files.{kind}.{ant}")
            gps[kind][ant] = read_pos(p, display_name=shown)
    return Recording(run=run, daq=daq, calibration=cal, gps=gps, display_names=names)


def _gnss_motion(rec: Recording, t0_gps_s: float) -> GnssMotion | None:
    """Antenna 1 of the best solution kind, on the DAQ's time base (for the rest detection)."""
    for kind in ("carrier_phase", "pseudorange"):
        if "antenna_1" in rec.gps.get(kind, {}):
            return gnss_motion_of_solution(rec.gps[kind]["antenna_1"],
                                           rec.run.base_llh).shifted(t0_gps_s)
    return None


def preprocess_run(rec: Recording, progress: Progress | None = None) -> Preprocessed:
    """Time sync (PPS/marker), calibration with turn-on biases, and the GPS tracks."""
    progress = progress or noop_progress
    run = rec.run
    daq_name = rec.display_names.get(run.daq_file, run.daq_file)
    progress("sync", 0.05)
    try:
        sync = synchronise(rec.daq.channel("time_reference"), run.sample_rate_hz, run.marker_utc)
    except ProcessingError as exc:
        raise ProcessingError(exc.message, file=daq_name) from exc
    n = rec.daq.n_scans
    t_gps_s = sync.t_gps_s(n)
    progress("calibration", 0.3)
    volts = {ch: rec.daq.channel(ch) for ch in IMU_CHANNELS if ch in rec.daq.channels}
    try:
        imu = calibrate_imu(volts, t_gps_s - t_gps_s[0], rec.calibration, sync.rate_hz,
                            run.base_llh[0], gnss=_gnss_motion(rec, float(t_gps_s[0])))
    except ProcessingError as exc:
        raise ProcessingError(exc.message, file=daq_name) from exc
    check_sensor_ranges(rec.daq, rec.calibration, imu.f_b_m_s2 / rec.calibration.g_m_s2,
                        imu.omega_b_deg_s)
    progress("gps", 0.6)
    tracks: dict[str, GpsTrack] = {}
    for kind, ants in rec.gps.items():
        if "antenna_2" in ants:
            tr = two_antenna_track(ants["antenna_1"], ants["antenna_2"], run.base_llh,
                                   float(run.antenna_baseline_m or 0.0),
                                   run.antenna_1_to_2_azimuth_in_body_deg)
        else:
            tr = single_antenna_track(ants["antenna_1"], run.base_llh)
        t0, t1 = t_gps_s[0], t_gps_s[-1]
        inside = (tr.t_gps_s >= t0) & (tr.t_gps_s <= t1)
        if not np.any(inside):
            fname = rec.display_names.get(run.gps_files[kind]["antenna_1"],
                                          run.gps_files[kind]["antenna_1"])
            raise ProcessingError(
                f"the {kind} solution ({tr.t_gps_s[0]:.0f}..{tr.t_gps_s[-1]:.0f} s GPS) does not "
                f"overlap the DAQ recording ({t0:.0f}..{t1:.0f} s GPS, labelled by run.json "
                f"marker_utc {run.marker_utc.isoformat()}): wrong marker_utc or GPS files of "
                "another session?", file=fname)
        tracks[kind] = tr
    progress("report", 0.9)
    week0, sow0 = t_gps_s_to_week_sow(t_gps_s[0])
    report: dict[str, Any] = {
        "recording": {
            "n_samples": int(n),
            "duration_s": float(t_gps_s[-1] - t_gps_s[0]),
            "start_t_gps_s": float(t_gps_s[0]),
            "start_gps_week": int(week0),
            "start_gps_sow": float(sow0),
            "sample_rate_hz": float(run.sample_rate_hz),
            "base_llh": list(run.base_llh),
            "marker_utc": run.marker_utc.isoformat().replace("+00:00", "Z"),
            "gps_solutions": sorted(tracks),
            "fusion_version": __version__,
        },
        "sync": sync.to_dict(),
        "calibration": imu.report,
        "gps": {kind: tr.to_dict() for kind, tr in tracks.items()},
    }
    imu_series: dict[str, FloatArray] = {"t_gps_s": t_gps_s}
    for ch, v in volts.items():
        imu_series[f"{ch}_V"] = v
    for i, ax in enumerate("xyz"):
        imu_series[f"f_{ax}_m_s2"] = imu.f_b_m_s2[:, i]
        imu_series[f"omega_{ax}_deg_s"] = imu.omega_b_deg_s[:, i]
    imu_series["temperature_degC"] = imu.temperature_degC
    series: dict[str, dict[str, FloatArray]] = {
        "imu": imu_series,
        "time_reference": {"t_gps_s": t_gps_s,
                           "time_reference_V": rec.daq.channel("time_reference")},
    }
    for kind, tr in tracks.items():
        series[f"gps_{kind}"] = track_series(tr)
    progress("done", 1.0)
    return Preprocessed(run=run, sync=sync, t_gps_s=t_gps_s, imu=imu, tracks=tracks,
                        report=report, series=series)



RUN_FIELDS: tuple[MetadataField, ...] = (
    MetadataField("sample_rate_hz", "number", "nominal DAQ sample rate", None, True,
                  minimum=0.0, maximum=10_000.0, unit="Hz"),
    MetadataField("daq_encoding", "choice", "how the DAQ file is written", "text",
                  choices=tuple(DAQ_ENCODINGS)),
    MetadataField("daq_channels", "list", "the DAQ file's columns, in order",
                  list(STANDARD_CHANNELS)),
    MetadataField("marker_utc", "string",
                  "UTC second at which the marker pulse starts (yyyy-mm-ddThh:mm:ssZ)", None,
                  True),
    MetadataField("base_llh", "vector3", "DGPS base station [lat_deg, lon_deg, h_m]: the "
                  "origin of the local NED frame", None, True),
    MetadataField("antenna_baseline_m", "number", "distance between the two rover antennas "
                  "(required with two antennas)", None, minimum=0.0, unit="m"),
    MetadataField("antenna_1_to_2_azimuth_in_body_deg", "number",
                  "azimuth of the antenna 1 -> 2 baseline in the body frame", 0.0, unit="deg"),
    MetadataField("imu_at_baseline_centre", "boolean",
                  "the IMU sits at the centre of the antenna baseline", True),
    MetadataField("daq_range_v", "vector2", "the DAQ's input range [low, high]: a sample "
                  "outside is refused naming its line and channel", list(DAQ_RANGE_V),
                  minimum=-1000.0, maximum=1000.0, unit="V"),
)

ENTRY = register(FormatEntry(
    name="daq-run",
    title="DAQ run (volts, PPS/marker, two-antenna DGPS)",
    description=("The paper's recording: a DAQ file of sensor voltages with the PPS/marker "
                 "time-reference channel, the sensor calibration, and RTKLIB .pos solutions "
                 "of one or two antennas (carrier phase and/or pseudorange)."),
    metadata_file=METADATA_FILE,
    format_tag=FORMAT,
    roles=(
        FileRole("daq_file", "DAQ samples in volts (text or float32/float64 binary)", True,
                 (".txt", ".csv", ".dat", ".bin")),
        FileRole("calibration_file", "sensor calibration (calibration.json)", True, (".json",)),
        FileRole("gps_files.carrier_phase.antenna_1",
                 "carrier-phase DGPS solution of antenna 1 (RTKLIB .pos)", False, (".pos",)),
        FileRole("gps_files.carrier_phase.antenna_2",
                 "carrier-phase DGPS solution of antenna 2 (RTKLIB .pos)", False, (".pos",)),
        FileRole("gps_files.pseudorange.antenna_1",
                 "pseudorange DGPS solution of antenna 1 (RTKLIB .pos)", False, (".pos",)),
        FileRole("gps_files.pseudorange.antenna_2",
                 "pseudorange DGPS solution of antenna 2 (RTKLIB .pos)", False, (".pos",)),
    ),
    fields=RUN_FIELDS,
    load=load_run,
    preprocess=preprocess_run,
    recording_type=Recording,
))
