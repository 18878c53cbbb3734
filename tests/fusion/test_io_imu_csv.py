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
