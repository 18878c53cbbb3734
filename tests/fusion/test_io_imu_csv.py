"""IMU CSV reader: the real drive's log, units, delimiters, offsets and refusals."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fusion.io import read_imu_csv

COLS = {"ax": 0, "ay": 1, "az": 2, "gx": 3, "gy": 4, "gz": 5, "tick_ms": 6}


def test_real_log(real_dir: Path) -> None:
    path = real_dir / "imu_1934.csv"
    raw = path.read_bytes()
    lines = raw.decode().splitlines()
    log = read_imu_csv(path, columns=COLS, acc_unit="g", gyro_unit="deg_s")
    assert log.n_samples == len(lines) == 54_860
    first = [float(v) for v in lines[0].split(",")]
    np.testing.assert_allclose(log.f_imu_m_s2[0], np.array(first[:3]) * 9.80665, rtol=1e-15)
    np.testing.assert_allclose(log.omega_imu_rad_s[0], np.radians(first[3:6]), rtol=1e-15)
    assert log.tick_ms is not None and log.tick_ms[0] == first[6] and log.time_s is None
    steps = np.diff(log.tick_ms)
    assert steps.min() >= 8 and np.median(steps) == 10  # ~100 Hz
    # z-up at rest: az about +1 g
    assert log.f_imu_m_s2[:100, 2].mean() == pytest.approx(1.006 * 9.80665, abs=0.05)
    assert int(log.line_end_offsets[-1]) == len(raw) == 2_475_762
    assert int(log.line_end_offsets[0]) == len(lines[0]) + 1
    assert raw[int(log.line_end_offsets[0]) - 1 : int(log.line_end_offsets[0])] == b"\n"


def test_units_delimiters_header_and_offsets(tmp_path: Path) -> None:
    text = "t;ax;ay;az;wx;wy;wz\n# note\n0.00; 0; 0; 9.8; 0.1; 0; 0\n\n0.01;1;2;3;0;0.2;0.3"
    p = tmp_path / "imu.csv"
    p.write_bytes(text.encode())
    cols = {"time_s": 0, "ax": 1, "ay": 2, "az": 3, "gx": 4, "gy": 5, "gz": 6}
    log = read_imu_csv(p, columns=cols, acc_unit="m_s2", gyro_unit="rad_s", has_header=True)
    assert log.time_s is not None and log.tick_ms is None
    np.testing.assert_array_equal(log.time_s, [0.0, 0.01])
    np.testing.assert_array_equal(log.f_imu_m_s2, [[0, 0, 9.8], [1, 2, 3]])
    np.testing.assert_array_equal(log.omega_imu_rad_s, [[0.1, 0, 0], [0, 0.2, 0.3]])
    ends = [text.index("0.00;") + len("0.00; 0; 0; 9.8; 0.1; 0; 0\n"), len(text)]
    np.testing.assert_array_equal(log.line_end_offsets, ends)
    np.testing.assert_array_equal(log.line, [3, 5])
    p.write_bytes(b"1 2 3 4 5 6 7\r\n2\t3\t4\t5\t6\t7\t8\r\n")
    crlf = read_imu_csv(p, columns=COLS, delimiter=None)
    np.testing.assert_array_equal(crlf.line_end_offsets, [15, 30])


ROW = "0.119,0.027,1.013,-0.671,3.082,0.198,261906"


@pytest.mark.parametrize(
    ("text", "line", "field", "match"),
    [
        (f"{ROW}\n0.1,0.2,0.3,1,2,3\n", 2, "tick_ms", "found 6"),
        (f"{ROW}\n0.1,0.2,x,1,2,3,261916\n", 2, "az", "not a number"),
        (f"{ROW}\n0.1,0.2,,1,2,3,261916\n", 2, "az", "empty"),
        (f"{ROW}\n0.1,0.2,0.3,nan,2,3,261916\n", 2, "gx", "not finite"),
        (f"{ROW}\n0.1,0.2,0.3,1,2,3,261900\n", 2, "tick_ms", "goes back"),
        ("", None, None, "no data lines"),
        ("0.1,0.2,0.3\n", 1, "columns", "column index 6"),
    ],
)
def test_errors(
    tmp_path: Path, raises_at, text: str, line: int | None, field: str | None, match: str
) -> None:
    p = tmp_path / "imu.csv"
    p.write_text(text)
    raises_at(
        lambda: read_imu_csv(p, columns=COLS, display_name="imu.csv"),
        file="imu.csv",
        line=line,
        field=field,
        match=match,
    )


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"columns": {"ax": 0, "ay": 1, "az": 2, "gx": 3, "gy": 4, "gz": 5}}, "columns"),
        ({"columns": {**COLS, "mag": 7}}, "columns"),
        ({"columns": {**COLS, "gz": 0}}, "columns"),
        ({"columns": COLS, "acc_unit": "mg"}, "acc_unit"),
        ({"columns": COLS, "gyro_unit": "rpm"}, "gyro_unit"),
    ],
)
def test_argument_errors(tmp_path: Path, raises_at, kwargs: dict, field: str) -> None:
    p = tmp_path / "imu.csv"
    p.write_text(ROW + "\n")
    raises_at(
        lambda: read_imu_csv(p, display_name="imu.csv", **kwargs), file="imu.csv", field=field
    )


def _rows(n: int, t0: int = 1000, step: int = 10) -> list[str]:
    return [f"0.01,0.02,1.0,0.1,0.2,0.3,{t0 + step * i}" for i in range(n)]


def test_partial_first_and_last_lines_skipped_with_byte_ranges(tmp_path: Path) -> None:
    """A logger started and stopped mid-line (walk_0827): both partial lines are skipped with
    their byte ranges, and the other lines keep the byte offsets of the file as it is."""
    rows = _rows(5)
    head = "1.0,0.1,0.2,0.3,990\n"  # the tail of a line: 5 fields
    tail = "0.01,0.02,1.0,"  # the start of one: no line end, an empty last field
    text = head + "\n".join(rows) + "\n" + tail
    p = tmp_path / "imu.csv"
    p.write_bytes(text.encode())
    log = read_imu_csv(p, columns=COLS, display_name="imu.csv")
    assert log.n_samples == 5
    np.testing.assert_array_equal(log.line, [2, 3, 4, 5, 6])
    assert [s["line"] for s in log.skipped_lines] == [1, 7]
    assert (log.skipped_lines[0]["byte_start"], log.skipped_lines[0]["byte_end"]) == (0, len(head))
    assert log.skipped_lines[1]["byte_start"] == len(text) - len(tail)
    assert log.skipped_lines[1]["byte_end"] == len(text)
    assert any("line 1 (bytes 0..20) skipped" in n for n in log.notes)
    assert any("line 7" in n and "no line end" in n for n in log.notes)
    # offsets of the original bytes: the end of line 2 is past the partial first line
    assert int(log.line_end_offsets[0]) == len(head) + len(rows[0]) + 1
    assert int(log.line_end_offsets[-1]) == len(text) - len(tail)


def test_a_broken_line_inside_is_an_error_naming_it(tmp_path: Path, raises_at) -> None:
    rows = _rows(6)
    rows[3] = "0.01,0.02,1.0,0.1,0.2"
    p = tmp_path / "imu.csv"
    p.write_text("\n".join(rows) + "\n")
    raises_at(lambda: read_imu_csv(p, columns=COLS, display_name="imu.csv"),
              file="imu.csv", line=4, field="gz", match="found 5")


def test_repeated_and_backward_ticks_dropped_and_gaps_reported(tmp_path: Path) -> None:
    rows = _rows(40)
    rows[10] = rows[9]  # a repeated sample (same tick)
    rows[20] = rows[20].rsplit(",", 1)[0] + ",1005"  # stamped before its predecessor
    later = [r.rsplit(",", 1)[0] + f",{int(r.rsplit(',', 1)[1]) + 500}" for r in rows[30:]]
    p = tmp_path / "imu.csv"
    p.write_text("\n".join(rows[:30] + later) + "\n")
    log = read_imu_csv(p, columns=COLS, display_name="imu.csv")
    assert log.n_samples == 38
    assert log.tick_ms is not None and np.all(np.diff(log.tick_ms) > 0)
    tm = log.timing
    assert (tm["n_duplicate"], tm["n_backward"], tm["first_dropped_line"]) == (1, 1, 11)
    assert tm["n_gaps"] == 1 and tm["longest_gap"] == 510 and tm["longest_gap_at_line"] == 31
    assert any("2 samples dropped" in n for n in log.notes)
    assert any("longest 510 ms before line 31" in n for n in log.notes)
    # more than a tenth going back: the time column cannot be used
    bad = _rows(20)
    for i in range(1, 20, 2):
        bad[i] = bad[i].rsplit(",", 1)[0] + ",0"
    p.write_text("\n".join(bad) + "\n")
    with pytest.raises(Exception, match="cannot be used"):
        read_imu_csv(p, columns=COLS)


def test_real_walk_log_as_published(real_walk_dir: Path) -> None:
    """walk_0827's log begins and ends with a partial line (PROVENANCE.md): read as it is, and
    its tag's byte counts (of the original CRLF file) still meet the kept lines."""
    from fusion.io import read_timetag
    from fusion.timing.ticksync import tag_arrival_t_gps_s

    path = real_walk_dir / "imu_1730.csv"
    raw = path.read_bytes()
    log = read_imu_csv(path, columns=COLS, display_name="imu_1730.csv")
    assert raw.count(b"\n") == 20_456 and not raw.endswith(b"\n")
    assert log.n_samples == 20_455  # 20,457 lines minus the two partial ones
    assert [s["line"] for s in log.skipped_lines] == [1, 20_457]
    assert log.skipped_lines[-1]["byte_end"] == len(raw) == 981_527
    tag = read_timetag(real_walk_dir / "imu_1730.csv.tag")
    assert tag.header == "TIMETAG RTKLIB EX"
    # CRLF position of the last kept line's end = LF offset + its line ends (= its line number)
    crlf_end = log.line_end_offsets + log.line
    assert int(crlf_end[-1]) <= int(tag.byte_offset[-1]) == 1_001_983
    arrival = tag_arrival_t_gps_s(log.line_end_offsets, tag, log.line)
    assert np.isfinite(arrival).all()
    assert np.all(np.diff(arrival) >= 0)
