"""run.json reader: the sample, defaults, single antenna, path safety and every refusal."""

from __future__ import annotations

import copy
import dataclasses
import json
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import pytest

from fusion.errors import InputFormatError
from fusion.io import STANDARD_CHANNELS, parse_run, read_run

BASE: dict[str, Any] = {
    "format": "field-run/1",
    "sample_rate_hz": 25.0,
    "daq_file": "daq.txt",
    "daq_encoding": "text",
    "calibration_file": "calibration.json",
    "gps_files": {"carrier_phase": {"antenna_1": "r1.pos", "antenna_2": "r2.pos"}},
    "marker_utc": "1998-05-14T09:58:45Z",
    "base_llh": [48.1316, 11.5497, 567.0],
    "antenna_baseline_m": 1.4,
}


def test_sample(sample_dir: Path) -> None:
    run = read_run(sample_dir / "run.json", display_name="run.json")
    assert run.sample_rate_hz == 25.0
    assert run.daq_encoding == "text"
    assert run.daq_channels == STANDARD_CHANNELS
    assert run.marker_utc == datetime(1998, 5, 14, 9, 58, 45, tzinfo=UTC)
    assert run.base_llh == (48.1316, 11.5497, 567.0)
    assert run.antenna_baseline_m == 1.4
    assert run.two_antennas
    assert set(run.gps_files) == {"carrier_phase", "pseudorange"}
    for name in run.files().values():
        assert run.path(name).is_file(), name
    doc = run.to_dict()
    assert json.loads(json.dumps(doc)) == doc
    assert doc["marker_utc"] == "1998-05-14T09:58:45Z"
    again = parse_run({k: v for k, v in doc.items() if k != "root"}, "again", Path(doc["root"]))
    assert dataclasses.replace(again, source=run.source) == run


def test_defaults_and_single_antenna() -> None:
    doc = copy.deepcopy(BASE)
    doc["gps_files"] = {"pseudorange": {"antenna_1": "sub/r1.pos"}}
    del doc["antenna_baseline_m"]
    del doc["format"]
    doc["note"] = "free text"
    run = parse_run(doc, "run.json", Path("/data/run7"))
    assert run.daq_channels == STANDARD_CHANNELS
    assert run.antenna_1_to_2_azimuth_in_body_deg == 0.0
    assert run.imu_at_baseline_centre is True
    assert run.antenna_baseline_m is None
    assert not run.two_antennas
    assert run.path("sub/r1.pos") == Path("/data/run7/sub/r1.pos")
    assert run.to_dict()["note"] == "free text"


@pytest.mark.parametrize(
    "name", ["/etc/passwd", "../x.pos", "a/../../x", "C:\\x.pos", "\\\\server\\x", "a\\..\\..\\x"]
)
def test_path_escapes_refused(name: str) -> None:
    run = parse_run(copy.deepcopy(BASE), "run.json", Path("/data/run7"))
    with pytest.raises(InputFormatError, match="run folder"):
        run.path(name)


def _set(doc: dict[str, Any], dotted: str, value: Any) -> None:
    keys = dotted.split(".")
    for k in keys[:-1]:
        doc = doc[k]
    if value is _DELETE:
        del doc[keys[-1]]
    else:
        doc[keys[-1]] = value


_DELETE = object()


@pytest.mark.parametrize(
    ("key", "value", "field", "match"),
    [
        ("format", "field-run/2", "format", "expected"),
        ("sample_rate_hz", 0, "sample_rate_hz", "outside"),
        ("sample_rate_hz", 20000, "sample_rate_hz", "outside"),
        ("sample_rate_hz", _DELETE, "sample_rate_hz", "missing"),
        ("daq_encoding", "int16", "daq_encoding", "not one of"),
        ("daq_channels", ["acc_x", "acc_y"], "daq_channels", "required channels missing"),
        ("daq_channels", "acc_x", "daq_channels", "list"),
        ("daq_file", "../daq.txt", "daq_file", "no '..'"),
        ("daq_file", "/abs/daq.txt", "daq_file", "not absolute"),
        ("daq_file", 7, "daq_file", "non-empty text"),
        ("calibration_file", _DELETE, "calibration_file", "missing"),
        ("gps_files", {}, "gps_files", "at least one"),
        ("gps_files", {"doppler": {"antenna_1": "a"}}, "gps_files.doppler", "unknown key"),
        (
            "gps_files.carrier_phase.antenna_1",
            _DELETE,
            "gps_files.carrier_phase.antenna_1",
            "missing",
        ),
        (
            "gps_files.carrier_phase.antenna_3",
            "a",
            "gps_files.carrier_phase.antenna_3",
            "unknown key",
        ),
        (
            "gps_files.carrier_phase.antenna_2",
            "../r2.pos",
            "gps_files.carrier_phase.antenna_2",
            "no '..'",
        ),
        ("marker_utc", "1998-05-14T09:58:45.5Z", "marker_utc", "whole second"),
        ("marker_utc", "1998-05-14T09:58:45+02:00", "marker_utc", "UTC"),
        ("marker_utc", "1998-05-14T09:58:45", "marker_utc", "UTC"),
        ("marker_utc", "1998-02-30T09:58:45Z", "marker_utc", "day is out of range"),
        ("marker_utc", "1979-05-14T09:58:45Z", "marker_utc", "GPS epoch"),
        ("base_llh", [48.0, 11.0], "base_llh", "expected [lat_deg"),
        ("base_llh", [91.0, 11.0, 500.0], "base_llh[0]", "outside"),
        ("base_llh", [48.0, 181.0, 500.0], "base_llh[1]", "outside"),
        ("base_llh", [48.0, 11.0, 20000.0], "base_llh[2]", "outside"),
        ("base_llh", [48.0, None, 500.0], "base_llh[1]", "expected a number"),
        ("antenna_baseline_m", _DELETE, "antenna_baseline_m", "missing"),
        ("antenna_baseline_m", -1.4, "antenna_baseline_m", "> 0"),
        (
            "antenna_1_to_2_azimuth_in_body_deg",
            "ahead",
            "antenna_1_to_2_azimuth_in_body_deg",
            "expected a number",
        ),
        ("imu_at_baseline_centre", "yes", "imu_at_baseline_centre", "true or false"),
        ("imu_at_baseline_center", True, "imu_at_baseline_center", "unknown key"),
    ],
)
def test_refusals(raises_at, key: str, value: Any, field: str, match: str) -> None:
    doc = copy.deepcopy(BASE)
    _set(doc, key, value)
    raises_at(
        lambda: parse_run(doc, "run.json", Path("/data")), file="run.json", field=field, match=match
    )


def test_json_syntax_error_names_line(tmp_path: Path, raises_at) -> None:
    p = tmp_path / "run.json"
    p.write_text('{\n  "sample_rate_hz": 25.0\n  "daq_file": "daq.txt"\n}\n')
    raises_at(
        lambda: read_run(p, display_name="run.json"),
        file="run.json",
        line=3,
        match="not valid JSON",
    )
