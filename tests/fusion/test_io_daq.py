"""DAQ reader: the sample file, binary round trips, speed and every malformed input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fusion.io import STANDARD_CHANNELS, read_daq

ROW = "-0.03296 -0.00763 -2.03125 2.51434 2.49390 2.51404 0.24048 0.00885"


def _write(tmp_path: Path, text: str, name: str = "daq.txt") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_sample_text(sample_dir: Path) -> None:
    path = sample_dir / "daq.txt"
    lines = [s for s in path.read_text().splitlines() if s.strip() and s[0] not in "#%"]
    daq = read_daq(path, encoding="text", channels=STANDARD_CHANNELS)
    assert daq.volts.shape == (len(lines), 8)
    assert daq.volts.dtype == np.float64
    assert daq.channels == STANDARD_CHANNELS
    np.testing.assert_array_equal(daq.volts[0], [float(v) for v in lines[0].split()])
    np.testing.assert_array_equal(daq.volts[-1], [float(v) for v in lines[-1].split()])
    # time reference: PPS high about 5 V, low about 0 V
    tref = daq.channel("time_reference")
    assert tref.max() > 4.5 and tref.min() < 0.5
    with pytest.raises(KeyError):
        daq.channel("no_such_channel")
    assert not daq.volts.flags.writeable


@pytest.mark.parametrize("encoding", ["float32", "float64"])
def test_binary_roundtrip(sample_dir: Path, tmp_path: Path, encoding: str) -> None:
    text = read_daq(sample_dir / "daq.txt", encoding="text")
    dtype = "<f4" if encoding == "float32" else "<f8"
    p = tmp_path / "daq.bin"
    p.write_bytes(text.volts.astype(dtype).tobytes())
    back = read_daq(p, encoding=encoding)
    np.testing.assert_array_equal(back.volts, text.volts.astype(dtype).astype(np.float64))
    if encoding == "float64":
        np.testing.assert_array_equal(back.volts, text.volts)


def test_channel_order_from_run(tmp_path: Path) -> None:
    order = ["time_reference", "temperature", "gyro_z", "acc_z", "acc_y", "acc_x"]
    p = _write(tmp_path, "5 25 2.5 -2.0 0.1 0.2\n0 25.1 2.4 -2.1 0.0 0.3\n")
    daq = read_daq(p, encoding="text", channels=order)
    np.testing.assert_array_equal(daq.channel("acc_x"), [0.2, 0.3])
    np.testing.assert_array_equal(daq.channel("time_reference"), [5.0, 0.0])


def test_mixed_separators_comments_blank_lines(tmp_path: Path) -> None:
    text = (
        "# header\n% matlab comment\n\n"
        "1,2,3,4,5,6,7,8\n"
        "  1;2\t3 , 4 ;5 6\t\t7 8   \n"
        "   \n"
        "1e-3 -2.5E+1 +3 .5 5. 6 7 8 # trailing note\r\n"
    )
    daq = read_daq(_write(tmp_path, text), encoding="text")
    assert daq.volts.shape == (3, 8)
    np.testing.assert_array_equal(daq.volts[1], np.arange(1, 9))
    np.testing.assert_array_equal(daq.volts[2, :4], [1e-3, -25.0, 3.0, 0.5])


def test_90k_lines_read_whole(sample_dir: Path, tmp_path: Path) -> None:
    """A long table (above the size where the reader switches parsers) gives every scan, equal
    to the short table's values repeated; its speed is in scripts/bench_readers.py."""
    lines = (sample_dir / "daq.txt").read_text().splitlines()
    data = [s for s in lines if not s.startswith("#")]
    short = read_daq(_write(tmp_path, lines[0] + "\n" + "\n".join(data) + "\n"), encoding="text")
    long_dir = tmp_path / "long"
    long_dir.mkdir()
    p = _write(long_dir, lines[0] + "\n" + "\n".join(data * 5) + "\n")
    daq = read_daq(p, encoding="text")
    assert daq.n_scans == 5 * len(data)
    np.testing.assert_array_equal(daq.volts[-short.n_scans:], short.volts)


@pytest.mark.parametrize(
    ("text", "line", "field", "match"),
    [
        (f"{ROW}\n1 2 3 4 5 6 7\n", 2, "time_reference", "found 7"),
        (f"{ROW}\n{ROW} 9\n", 2, "column 9", "found 9"),
        (f"# c\n{ROW}\n1 2 3 x 5 6 7 8\n", 3, "gyro_x", "not a number"),
        (f"{ROW}\n1 2 3 4 5 6 7 nan\n", 2, "time_reference", "not finite"),
        (f"{ROW}\n1 2 inf 4 5 6 7 8\n", 2, "acc_z", "not finite"),
        (f"{ROW}\n1 2 3 4 5 6 -Infinity 8\n", 2, "temperature", "not finite"),
        (f"{ROW}\n1 2 3 4 5 6 7 1e999\n", 2, "time_reference", "overflows"),
        (f"{ROW}\n1,5 2 3 4 5 6 7 8\n", 2, "column 9", "found 9"),
        (f"{ROW}\n1,,2 3 4 5 6 7\n", 2, "time_reference", "found 7"),
        (f"{ROW}\n1 2 3 4 5 6 7 0x10\n", 2, "time_reference", "not a number"),
        (f"{ROW}\n1 2 3 4 5 6 7 1_0\n", 2, "time_reference", "not a number"),
        (f'{ROW}\n1 2 3 4 5 6 7 "8"\n', 2, "time_reference", "not a number"),
        (f"{ROW}\n1 2 3 4 5 6 7 NA\n", 2, "time_reference", "not a number"),
        (f"{ROW}\n1 2 3 4 5 6 7 8 9 10\n", 2, "column 9", "found 10"),
        (f"1 2 3\n{ROW}\n", 1, "gyro_x", "found 3"),
    ],
)
def test_text_errors(
    tmp_path: Path, raises_at, text: str, line: int, field: str, match: str
) -> None:
    p = _write(tmp_path, text)
    raises_at(
        lambda: read_daq(p, encoding="text", display_name="my daq.txt"),
        file="my daq.txt",
        line=line,
        field=field,
        match=match,
    )


def test_error_far_down_a_long_file(sample_dir: Path, tmp_path: Path, raises_at) -> None:
    lines = (sample_dir / "daq.txt").read_text().splitlines()
    tokens = lines[15000].split()
    tokens[1] = "?"
    lines[15000] = " ".join(tokens)
    p = _write(tmp_path, "\n".join(lines) + "\n")
    raises_at(
        lambda: read_daq(p, encoding="text", display_name="d.txt"),
        file="d.txt",
        line=15001,
        field="acc_y",
        match="'?' is not a number",
    )


def test_empty_and_comment_only(tmp_path: Path, raises_at) -> None:
    p = _write(tmp_path, "")
    raises_at(lambda: read_daq(p, encoding="text", display_name="e"), file="e", match="empty")
    p = _write(tmp_path, "# only a comment\n\n   \n")
    raises_at(lambda: read_daq(p, encoding="text", display_name="c"), file="c", match="no scans")
    p.write_bytes(b"")
    raises_at(lambda: read_daq(p, encoding="float32", display_name="b"), file="b", match="empty")


def test_binary_bytes_in_text(tmp_path: Path, raises_at) -> None:
    p = tmp_path / "daq.txt"
    p.write_bytes((ROW + "\n" + ROW + "\n").encode() + np.arange(8, dtype="<f4").tobytes())
    raises_at(lambda: read_daq(p, encoding="text", display_name="x"), file="x", line=3, match="NUL")
    p.write_bytes((ROW + "\n").encode() + b"\xff\xfe 1 2 3 4 5 6 7 8\n")
    raises_at(
        lambda: read_daq(p, encoding="text", display_name="x"), file="x", line=2, match="UTF-8"
    )


def test_binary_errors(tmp_path: Path, raises_at) -> None:
    p = tmp_path / "daq.bin"
    p.write_bytes(np.zeros(8 * 3 + 5, dtype="<f4").tobytes())
    raises_at(
        lambda: read_daq(p, encoding="float32", display_name="b"),
        file="b",
        field="daq_encoding",
        match="3 scans and 20 bytes",
    )
    v = np.zeros((10, 8))
    v[7, 4] = np.nan
    p.write_bytes(v.astype("<f8").tobytes())
    raises_at(
        lambda: read_daq(p, encoding="float64", display_name="b"),
        file="b",
        epoch=7,
        field="gyro_y",
        match="not finite",
    )
    v[7, 4] = 0.0
    v[9, 0] = np.inf
    p.write_bytes(v.astype("<f4").tobytes())
    raises_at(
        lambda: read_daq(p, encoding="float32", display_name="b"), file="b", epoch=9, field="acc_x"
    )


@pytest.mark.parametrize(
    ("channels", "match"),
    [
        (["acc_x", "acc_y", "acc_z", "gyro_z", "temperature"], "time_reference"),
        (
            ["acc_x", "acc_y", "acc_z", "gyro_z", "temperature", "time_reference", "acc_x"],
            "repeated",
        ),
        (["acc_x", "", "acc_z"], "non-empty"),
        ("acc_x", "non-empty"),
    ],
)
def test_channel_errors(tmp_path: Path, raises_at, channels, match: str) -> None:
    p = _write(tmp_path, ROW + "\n")
    raises_at(
        lambda: read_daq(p, encoding="text", channels=channels, display_name="d"),
        file="d",
        field="daq_channels",
        match=match,
    )


def test_unknown_encoding_and_missing_file(tmp_path: Path, raises_at) -> None:
    p = _write(tmp_path, ROW + "\n")
    raises_at(
        lambda: read_daq(p, encoding="int16", display_name="d"), file="d", field="daq_encoding"
    )
    raises_at(
        lambda: read_daq(tmp_path / "nope.txt", encoding="text", display_name="n"),
        file="n",
        match="not found",
    )


# --------------------------------------------------------------------------- physical ranges


@pytest.fixture(scope="module")
def small_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A short simulated run folder (text DAQ), written once."""
    from fusion.simulate import SimParams, simulate_run

    out = tmp_path_factory.mktemp("range") / "run"
    simulate_run(out, SimParams(seed=4, duration_s=200.0, rest0_s=120.0, rest1_s=10.0,
                                sample_rate_hz=25.0, daq_lead_s=30.0, gps_lag_s=5.0,
                                float_s=10.0, marker_after_s=20.0, stops=0))
    return out


def _copy_run(src: Path, dst: Path) -> Path:
    import shutil

    shutil.copytree(src, dst)
    return dst


def _set_value(path: Path, line: int, channel_index: int, value: str) -> None:
    lines = path.read_text().split("\n")
    tokens = lines[line - 1].split()
    tokens[channel_index] = value
    lines[line - 1] = " ".join(tokens)
    path.write_text("\n".join(lines))


def test_57_volts_on_acc_x_is_refused_naming_line_and_channel(
        small_run: Path, tmp_path: Path, raises_at) -> None:
    from fusion.formats import load_recording

    run = _copy_run(small_run, tmp_path / "run")
    _set_value(run / "daq.txt", 2001, 0, "57.0")
    err = raises_at(lambda: load_recording(run), file="daq.txt", line=2001, field="acc_x",
                    match="outside the DAQ's range [-10, 10] V")
    assert "57" in err.message and "daq_range_v" in err.message


def test_declared_daq_range_and_binary_scans(small_run: Path, tmp_path: Path,
                                             raises_at) -> None:
    import json

    from fusion.formats import load_recording
    from fusion.io import read_daq

    run = _copy_run(small_run, tmp_path / "run")
    doc = json.loads((run / "run.json").read_text())
    # a DAQ of +-5 V: the PPS at about 5 V plus noise reaches above it
    doc["daq_range_v"] = [-5.0, 5.0]
    (run / "run.json").write_text(json.dumps(doc))
    err = raises_at(lambda: load_recording(run), file="daq.txt",
                    line=_first_line_above(run / "daq.txt", 7, 5.0), field="time_reference")
    assert "samples outside" in err.message  # the count and the last line
    doc["daq_range_v"] = [-10.0, 10.0]
    (run / "run.json").write_text(json.dumps(doc))
    assert load_recording(run).run.daq_range_v == (-10.0, 10.0)
    # binary: the scan's 0-based index and byte offset
    volts = read_daq(run / "daq.txt", encoding="text").volts.copy()
    volts[1234, 5] = -11.0
    (run / "daq.bin").write_bytes(volts.astype("<f4").tobytes())
    doc.update(daq_file="daq.bin", daq_encoding="float32")
    (run / "run.json").write_text(json.dumps(doc))
    err = raises_at(lambda: load_recording(run), file="daq.bin", epoch=1234, field="gyro_z")
    for bad, key in (([5.0, -5.0], "daq_range_v"), ([0, "x"], "daq_range_v[1]"),
                     ([-10.0], "daq_range_v")):
        doc["daq_range_v"] = bad
        (run / "run.json").write_text(json.dumps(doc))
        raises_at(lambda: load_recording(run), file="run.json", field=key)


def _first_line_above(path: Path, column: int, limit_v: float) -> int:
    for i, s in enumerate(path.read_text().split("\n")):
        tok = s.split()
        if tok and not s.startswith("#") and abs(float(tok[column])) > limit_v:
            return i + 1
    raise AssertionError("no sample above the limit")


def test_temperature_and_sensor_ranges(small_run: Path, tmp_path: Path, raises_at) -> None:
    import json

    from fusion.formats import load_recording, preprocess

    run = _copy_run(small_run, tmp_path / "run")
    # 5 V on the temperature channel is within the DAQ's range but 500 degC
    _set_value(run / "daq.txt", 301, 6, "5.0")
    err = raises_at(lambda: load_recording(run), file="daq.txt", line=301, field="temperature",
                    match="what the sensor can read [-55, 125] degC")
    assert "500" in err.message
    # a declared temperature range is the one checked
    _set_value(run / "daq.txt", 301, 6, "0.3")  # 30 degC
    cal = json.loads((run / "calibration.json").read_text())
    cal["ranges"] = {"temperature_degC": [-10.0, 25.0]}
    (run / "calibration.json").write_text(json.dumps(cal))
    raises_at(lambda: load_recording(run), file="daq.txt", line=301, field="temperature",
              match="ranges.temperature_degC")
    # the accelerometers' full scale: 1 g on z is beyond a declared 0.5 g
    cal["ranges"] = {"accelerometer_g": 0.5, "gyroscope_deg_s": 300.0}
    (run / "calibration.json").write_text(json.dumps(cal))
    rec = load_recording(run)
    raises_at(lambda: preprocess(rec), file="daq.txt", line=2, field="acc_z",
              match="what the sensor can output")
    cal["ranges"] = {"accelerometer_g": 2.0, "gyroscope_deg_s": 300.0}
    (run / "calibration.json").write_text(json.dumps(cal))
    pre = preprocess(load_recording(run))
    assert pre.t_gps_s.size > 0
    cal["ranges"] = {"accelerometer_g": -2.0}
    (run / "calibration.json").write_text(json.dumps(cal))
    raises_at(lambda: load_recording(run), file="calibration.json",
              field="ranges.accelerometer_g")


def test_imu_log_in_physical_units_beyond_its_full_scale(tmp_path: Path, raises_at) -> None:
    from fusion.errors import ConfigError
    from fusion.formats.imu_log import ImuLogSpec
    from fusion.io import read_imu_csv
    from fusion.io.imu_csv import check_imu_range

    cols = {"ax": 0, "ay": 1, "az": 2, "gx": 3, "gy": 4, "gz": 5, "tick_ms": 6}
    rows = [f"0.01,-0.02,1.0,0.5,-0.3,0.1,{10 * k}" for k in range(400)]
    rows[150] = "0.01,-0.02,1.0,0.5,-2500.0,0.1,1500"  # a gyro beyond 2000 deg/s
    rows[300] = "17.5,-0.02,1.0,0.5,-0.3,0.1,3000"  # 17.5 g
    p = tmp_path / "imu.csv"
    p.write_text("\n".join(rows) + "\n")
    log = read_imu_csv(p, columns=cols, display_name="imu.csv")
    raises_at(lambda: check_imu_range(log), file="imu.csv", line=301, field="ax",
              match="17.5 g is beyond what the IMU can output (+-16 g")
    raises_at(lambda: check_imu_range(log, accelerometer_g=20.0), file="imu.csv", line=151,
              field="gy", match="-2500 deg/s")
    check_imu_range(log, accelerometer_g=20.0, gyroscope_deg_s=4000.0)
    # a 2 g / 250 deg/s IMU declared: 1 g at rest is fine, 2.5 g is not
    raises_at(lambda: check_imu_range(log, accelerometer_g=2.0, gyroscope_deg_s=4000.0),
              file="imu.csv", line=301, field="ax")
    spec = ImuLogSpec.from_dict({"columns": cols, "sensor_range": {"accelerometer_g": 2.0}})
    assert spec.sensor_range == (2.0, 2000.0)
    assert ImuLogSpec.from_dict(spec.to_dict()) == spec
    for bad, key in (({"acc": 2}, "sensor_range.acc"),
                     ({"gyroscope_deg_s": -1}, "sensor_range.gyroscope_deg_s"),
                     (5, "sensor_range")):
        with pytest.raises(ConfigError) as info:
            ImuLogSpec.from_dict({"columns": cols, "sensor_range": bad})
        assert info.value.key == key
