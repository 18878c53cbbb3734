"""truth.csv reader on the sample, and its refusals."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from fusion.io import read_truth_csv
from fusion.timing.timebase import week_sow_to_t_gps_s


def test_sample_truth(sample_dir: Path) -> None:
    lines = (sample_dir / "truth.csv").read_text().splitlines()
    truth = read_truth_csv(sample_dir / "truth.csv")
    assert truth.t_gps_s.shape == (len(lines) - 1,)
    first = [float(v) for v in lines[1].split(",")]
    assert truth.t_gps_s[0] == week_sow_to_t_gps_s(first[0], first[1])
    assert (truth.north_m[0], truth.east_m[0], truth.heading_deg[0]) == (
        first[2],
        first[3],
        first[6],
    )
    extra = json.loads((sample_dir / "truth_extra.json").read_text())
    t0 = week_sow_to_t_gps_s(extra["daq_first_sample_gps_week"], extra["daq_first_sample_gps_sow"])
    assert abs(truth.t_gps_s[0] - t0) < 1e-3
    np.testing.assert_allclose(np.diff(truth.t_gps_s), 0.04, atol=1e-3)  # 25 Hz
    np.testing.assert_allclose(truth.psi_rad, np.radians(truth.heading_deg))


def test_extra_columns_and_errors(tmp_path: Path, raises_at) -> None:
    p = tmp_path / "t.csv"
    head = "gps_week,gps_sow,north_m,east_m,v_north_m_s,v_east_m_s,heading_deg,speed_m_s\n"
    p.write_text(head + "957,1.0,1,2,3,4,5,6\n957,2.0,1,2,3,4,5,7\n")
    truth = read_truth_csv(p)
    np.testing.assert_array_equal(truth.extra["speed_m_s"], [6, 7])
    p.write_text(head + "957,1.0,1,2,3,4,5,6\n957,1.0,1,2,3,4,5,7\n")
    raises_at(
        lambda: read_truth_csv(p, display_name="truth.csv"),
        file="truth.csv",
        line=3,
        field="gps_sow",
    )
    p.write_text(head.replace("east_m,", "") + "957,1.0,1,3,4,5,6\n")
    raises_at(
        lambda: read_truth_csv(p, display_name="truth.csv"),
        file="truth.csv",
        line=1,
        field="east_m",
    )
    p.write_text(head + "957,1.0,1,2,3,4,x,6\n")
    raises_at(
        lambda: read_truth_csv(p, display_name="truth.csv"),
        file="truth.csv",
        line=2,
        field="heading_deg",
    )
