"""DAQ reader: the sample file, binary round trips, speed and every malformed input."""

from __future__ import annotations

import time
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


def test_speed_90k_lines(sample_dir: Path, tmp_path: Path) -> None:
    lines = (sample_dir / "daq.txt").read_text().splitlines()
    data = [s for s in lines if not s.startswith("#")]
    p = _write(tmp_path, lines[0] + "\n" + "\n".join(data * 5) + "\n")
    read_daq(p, encoding="text")  # warm up imports and caches
    t0 = time.perf_counter()
    daq = read_daq(p, encoding="text")
    elapsed = time.perf_counter() - t0
    assert daq.n_scans == 5 * len(data)
    assert elapsed < 0.6, f"{elapsed:.3f} s for {daq.n_scans} lines"  # target 0.3 s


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
