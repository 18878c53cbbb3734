"""The README's scripted session (examples/scripted_session.py) against the real server."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def test_readme_scripted_session(server: str, sample_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    p = subprocess.run(
        [sys.executable, str(REPO / "examples" / "scripted_session.py"), str(sample_dir),
         "--base", server, "--out", str(out)],
        capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stdout + p.stderr
    assert "configuration differences: {'update.every_s'" in p.stdout, p.stdout
    for name in ("cp_1_s.csv", "cp_4_s.csv"):
        header = (out / name).read_text().splitlines()[0]
        assert header.startswith("gps_week,gps_sow,north_m,east_m")


def test_readme_curl_session(server: str, sample_dir: Path, tmp_path: Path) -> None:
    import shutil

    import pytest

    if shutil.which("curl") is None:
        pytest.skip("curl not installed: the curl session is not run")
    p = subprocess.run(["bash", str(REPO / "examples" / "scripted_session.sh"), str(sample_dir),
                        server], capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert p.returncode == 0, p.stdout + p.stderr
    assert "update.every_s" in p.stdout, p.stdout
    assert len(list(tmp_path.glob("trajectory_*.csv"))) == 2
