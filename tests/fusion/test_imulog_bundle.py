"""The imulog.json upload bundle (fusion.formats.imu_log.bundle): drive_0708 and bad bundles."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from drive_0708_example import MOUNTING_RPY_DEG

from fusion.errors import InputFormatError
from fusion.formats.imu_log import load_imu_log_recording
from fusion.formats.imu_log.bundle import FORMAT, preprocess_imulog_bundle, read_imulog_bundle

DRIVE_DOC: dict[str, Any] = {
    "format": FORMAT,
    "imu_file": "imu_1934.csv",
    "pos_file": "gnss_1934_sf.pos",
    "tag_file": "imu_1934.csv.tag",
    "columns": {"ax": 0, "ay": 1, "az": 2, "gx": 3, "gy": 4, "gz": 5, "tick_ms": 6},
    "acc_unit": "g",
    "gyro_unit": "deg_s",
    "mounting_rpy_deg": [list(r) for r in MOUNTING_RPY_DEG],
    "logger_delay_s": 0.125,
    "residual_offset": "estimate",
    "lever_arm_imu_m": [0, 0, -0.65],
    "lever_arm_antenna_m": [0, -0.05, -0.65],
    "pitch_compensation": "attitude",
}


def _bundle(folder: Path, doc: dict[str, Any], files: tuple[str, ...] = ()) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "imulog.json").write_text(json.dumps(doc, indent=1))
    for f in files:
        (folder / f).write_text("x\n")
    return folder


def test_drive_bundle_matches_the_loader(real_drive_dir: Path, tmp_path: Path) -> None:
    for f in ("imu_1934.csv", "imu_1934.csv.tag", "gnss_1934_sf.pos"):
        shutil.copy(real_drive_dir / f, tmp_path / f)
    _bundle(tmp_path, DRIVE_DOC)
    b = read_imulog_bundle(tmp_path)
    assert b.imu.n_samples == 54860 and b.pos.n_epochs == 2197 and b.tag is not None
    pre = preprocess_imulog_bundle(b)
    assert pre.report["sync"]["residual_offset_s"] == pytest.approx(-0.131, abs=0.01)
    assert pre.report["recording"]["bundle"]["format"] == FORMAT
    direct = load_imu_log_recording(
        real_drive_dir / "imu_1934.csv", real_drive_dir / "gnss_1934_sf.pos",
        columns=DRIVE_DOC["columns"], mounting_rpy_deg=MOUNTING_RPY_DEG,
        tag=real_drive_dir / "imu_1934.csv.tag", logger_delay_s=0.125,
        lever_arm_imu_m=(0, 0, -0.65), lever_arm_antenna_m=(0, -0.05, -0.65),
        pitch_compensation="attitude")
    np.testing.assert_array_equal(pre.t_gps_s, direct.t_gps_s)
    np.testing.assert_array_equal(pre.imu.f_b_m_s2, direct.imu.f_b_m_s2)


def _base_doc(**changes: Any) -> dict[str, Any]:
    d = dict(DRIVE_DOC)
    d.update(changes)
    return {k: v for k, v in d.items() if v is not None}


FILES = ("imu_1934.csv", "gnss_1934_sf.pos", "imu_1934.csv.tag")


@pytest.mark.parametrize(("changes", "field"), [
    ({"sample_rate": 100}, "sample_rate"),
    ({"acc_unit": "mg"}, "acc_unit"),
    ({"gyro_unit": "rpm"}, "gyro_unit"),
    ({"format": "imu-log/2"}, "format"),
    ({"imu_file": None}, "imu_file"),
    ({"tag_file": None}, "time_offset_s"),
    ({"time_offset_s": 1.4e9}, "tag_file"),
    ({"columns": {"ax": 0, "ay": 1, "az": 2, "gx": 3, "gy": 4, "gz": 5}}, "columns.tick_ms"),
    ({"mounting_rpy_deg": [[180, 0]]}, "mounting_rpy_deg[0]"),
    ({"pos_file": "../gnss.pos"}, "pos_file"),
    ({"pitch_compensation": "imu"}, "pitch_compensation"),
])
def test_bad_documents_name_file_and_field(tmp_path: Path, changes: dict[str, Any],
                                          field: str) -> None:
    _bundle(tmp_path, _base_doc(**changes), FILES)
    with pytest.raises(InputFormatError) as ei:
        read_imulog_bundle(tmp_path)
    assert ei.value.file == "imulog.json"
    assert ei.value.field == field


def test_missing_named_file(tmp_path: Path) -> None:
    _bundle(tmp_path, DRIVE_DOC, ("imu_1934.csv", "imu_1934.csv.tag"))
    with pytest.raises(InputFormatError) as ei:
        read_imulog_bundle(tmp_path)
    assert ei.value.field == "pos_file" and "gnss_1934_sf.pos" in ei.value.message


def test_missing_imulog_json(tmp_path: Path) -> None:
    with pytest.raises(InputFormatError) as ei:
        read_imulog_bundle(tmp_path)
    assert ei.value.file == "imulog.json"


def test_bad_csv_line_is_named(tmp_path: Path) -> None:
    _bundle(tmp_path, DRIVE_DOC, ("gnss_1934_sf.pos", "imu_1934.csv.tag"))
    (tmp_path / "imu_1934.csv").write_text(
        "0.0,0.0,1.0,0.1,0.2,0.3,1000\n0.0,0.0,abc,0.1,0.2,0.3,1010\n")
    with pytest.raises(InputFormatError) as ei:
        read_imulog_bundle(tmp_path, display_names={"imu_1934.csv": "my_imu.csv"})
    assert ei.value.file == "my_imu.csv" and ei.value.line == 2


def test_cli_on_the_drive_bundle_with_default_settings(real_drive_dir: Path, tmp_path: Path,
                                                        capsys: pytest.CaptureFixture[str]
                                                        ) -> None:
    """`python -m fusion process` on the imulog.json folder, the augmented model with its
    default settings (raised to the rest-phase floors), RTS, positions every 4 s: the issue's
    bars at the withheld epochs, printed and in metrics.json."""
    from fusion.cli import main as cli_main

    for f in ("imu_1934.csv", "imu_1934.csv.tag", "gnss_1934_sf.pos"):
        shutil.copy(real_drive_dir / f, tmp_path / f)
    _bundle(tmp_path, DRIVE_DOC)
    cfg = tmp_path / "cfg.json"
    cfg.write_text(json.dumps({"model": "augmented", "smoother": True, "update": {"every_s": 4}}))
    assert cli_main(["process", str(tmp_path), "--out", str(tmp_path / "out"),
                     "--config", str(cfg)]) == 0
    w = json.loads((tmp_path / "out" / "metrics.json").read_text())["withheld"]
    assert w["fused"]["rms_m"] <= 0.05 and w["forward"]["rms_m"] <= 0.5
    assert w["fused"]["n_epochs"] > 1500
    out = capsys.readouterr().out
    assert "forward filter at the" in out and "withheld epochs" in out
    # self-checks without truth: the fused track beats the GNSS alone, the recording's own
    # figures agree with its settings (no warning), and the CLI prints them
    sc = json.loads((tmp_path / "out" / "metrics.json").read_text())["self_checks"]
    assert sc["gnss_baseline"]["smoothed"]["ratio"] < 0.2
    assert sc["gnss_baseline"]["forward"]["ratio"] < 1.0
    assert sc["warnings"] == []
    assert "self-check smoothed:" in out and "warning [" not in out
