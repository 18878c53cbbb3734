"""RTKLIB time-tag reader: the real drive's tags and malformed files."""

from __future__ import annotations

import struct
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from fusion.io import read_imu_csv, read_timetag
from fusion.timing.timebase import gpst_calendar_to_t_gps_s

IMU_COLUMNS = {"ax": 0, "ay": 1, "az": 2, "gx": 3, "gy": 4, "gz": 5, "tick_ms": 6}


def test_real_imu_tag(real_dir: Path) -> None:
    tag = read_timetag(real_dir / "imu_1934.csv.tag")
    assert tag.header == "TIMETAG RTKLIB demo5"
    assert tag.tick_ms.size == tag.byte_offset.size == 37_632
    assert tag.tick_ms.dtype == np.uint32 and tag.byte_offset.dtype == np.uint64
    assert int(tag.byte_offset[-1]) == 2_530_622
    start = gpst_calendar_to_t_gps_s(datetime(2025, 7, 8, 19, 34, 21, 854000, tzinfo=UTC))
    assert abs(tag.start_t_gps_s - start) < 1e-6
    assert (np.diff(tag.tick_ms.astype(np.int64)) >= 0).all()
    np.testing.assert_allclose(tag.t_gps_s[0], start + tag.tick_ms[0] * 1e-3)
    # the log ends when the IMU file ends: CRLF byte count = LF bytes + one per line
    imu = read_imu_csv(real_dir / "imu_1934.csv", columns=IMU_COLUMNS)
    crlf_end = imu.line_end_offsets + np.arange(1, imu.n_samples + 1)
    assert int(crlf_end[-1]) == int(tag.byte_offset[-1])


def test_real_gnss_tag(real_dir: Path) -> None:
    tag = read_timetag(real_dir / "gnss_1934.ubx.tag")
    assert tag.tick_ms.size == (56_364 - 76) // 8
    start = gpst_calendar_to_t_gps_s(datetime(2025, 7, 8, 19, 34, 18, tzinfo=UTC))
    assert start <= tag.start_t_gps_s < start + 1.0


def _tag(
    tmp_path: Path,
    records: list[tuple[int, int]],
    *,
    magic: bytes = b"TIMETAG RTKLIB x",
    fraction: float = 0.25,
    extra: bytes = b"",
) -> Path:
    head = magic.ljust(60, b"\0") + struct.pack("<IId", 1000, 1_436_038_461, fraction)
    body = b"".join(struct.pack("<II", t, b) for t, b in records)
    p = tmp_path / "x.tag"
    p.write_bytes(head + body + extra)
    return p


def test_synthetic_roundtrip(tmp_path: Path) -> None:
    tag = read_timetag(_tag(tmp_path, [(0, 0), (10, 44), (20, 44), (31, 200)]))
    assert tag.tick_f == 1000
    assert tag.start_t_gps_s == 1_436_038_461 - 315_964_800 + 0.25
    np.testing.assert_array_equal(tag.tick_ms, [0, 10, 20, 31])
    np.testing.assert_array_equal(tag.byte_offset, [0, 44, 44, 200])


def test_errors(tmp_path: Path, raises_at) -> None:
    p = tmp_path / "short.tag"
    p.write_bytes(b"TIMETAG RTKLIB")
    raises_at(lambda: read_timetag(p, display_name="t"), file="t", field="header", match="shorter")
    p = _tag(tmp_path, [(0, 0)], magic=b"NOT A TAG FILE")
    raises_at(
        lambda: read_timetag(p, display_name="t"), file="t", field="header", match="not an RTKLIB"
    )
    p = _tag(tmp_path, [(0, 0), (5, 9)], extra=b"\1\2\3")
    raises_at(
        lambda: read_timetag(p, display_name="t"),
        file="t",
        epoch=2,
        field="record",
        match="not a whole number",
    )
    p = _tag(tmp_path, [(0, 0), (5, 9), (4, 12)])
    raises_at(lambda: read_timetag(p, display_name="t"), file="t", epoch=2, field="tick_ms")
    p = _tag(tmp_path, [(0, 0), (5, 9), (6, 8)])
    raises_at(lambda: read_timetag(p, display_name="t"), file="t", epoch=2, field="byte_offset")
    p = _tag(tmp_path, [(0, 0)], fraction=1.5)
    raises_at(lambda: read_timetag(p, display_name="t"), file="t", field="start time")


def test_any_rtklib_build_is_read_alike(tmp_path: Path) -> None:
    """RTKLIB-EX writes 'TIMETAG RTKLIB EX' (walk_0827): the same layout as demo5."""
    records = [(0, 0), (10, 44), (31, 200)]
    demo5 = read_timetag(_tag(tmp_path, records, magic=b"TIMETAG RTKLIB demo5"))
    ex = read_timetag(_tag(tmp_path, records, magic=b"TIMETAG RTKLIB EX"))
    assert (demo5.version, ex.version) == ("demo5", "EX")
    assert ex.start_t_gps_s == demo5.start_t_gps_s and ex.tick_f == demo5.tick_f
    np.testing.assert_array_equal(ex.byte_offset, demo5.byte_offset)


def test_real_walk_tag_ex(real_walk_dir: Path) -> None:
    tag = read_timetag(real_walk_dir / "imu_1730.csv.tag")
    assert tag.version == "EX" and tag.tick_ms.size == (76_556 - 76) // 8
    start = gpst_calendar_to_t_gps_s(datetime(2025, 8, 28, 17, 30, 40, 961000, tzinfo=UTC))
    assert abs(tag.start_t_gps_s - start) < 1e-6
    assert int(tag.byte_offset[-1]) == 1_001_983  # of the original CRLF file (PROVENANCE)
