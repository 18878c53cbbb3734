"""Dropping a recording's metadata file with its data files: the upload form (built from GET
/formats) is filled from it for review and it is what gets stored and processed. drive_0708 with
docs/examples/drive_0708.imulog.json reaches the documented figures (README: withheld RTK
epochs at 4 s, augmented + RTS about 0.03 m) with docs/examples/drive_0708.config.json."""

from __future__ import annotations

import json
import re
import time
from pathlib import Path

import httpx
import pytest

pytestmark = pytest.mark.browser

REPO = Path(__file__).resolve().parents[2]
EXAMPLE = REPO / "docs" / "examples" / "drive_0708.imulog.json"
CONFIG = REPO / "docs" / "examples" / "drive_0708.config.json"


def _wait_solution(server: str, sol_id: str, timeout_s: float = 600) -> dict:
    deadline = time.monotonic() + timeout_s
    while True:
        sol = httpx.get(f"{server}/api/v1/solutions/{sol_id}", timeout=30).json()
        if sol["status"] not in ("queued", "running"):
            return sol
        if time.monotonic() > deadline:
            pytest.fail(f"solution {sol_id} still {sol['status']} after {timeout_s:g} s")
        time.sleep(1)


def test_dropped_imulog_json_fills_the_form_and_reaches_the_documented_figures(
        page, server: str, real_drive_dir: Path) -> None:  # type: ignore[no-untyped-def]
    example = json.loads(EXAMPLE.read_text())
    config = json.loads(CONFIG.read_text())
    data = [real_drive_dir / n for n in ("imu_1934.csv", "imu_1934.csv.tag", "gnss_1934_sf.pos",
                                         "gnss_1934.ubx.tag")]
    failed: list[str] = []
    page.on("response", lambda r: failed.append(f"{r.status} {r.url}")
            if "/api/v1/" in r.url and r.status >= 400 else None)
    page.goto("/#/upload")
    page.set_input_files("#file-input", [str(EXAMPLE)] + [str(p) for p in data])

    # the form is the IMU log's, filled from the dropped document for review
    form = page.locator('#meta-form[data-format="imu-log"]')
    form.wait_for(timeout=30_000)
    assert "filled from drive_0708.imulog.json" in form.locator("legend").inner_text()
    assert page.locator("#meta-kind-row").is_hidden()  # no format to choose: the file says it
    assert "sent as imulog.json" in page.locator("#meta-notes").inner_text()
    assert page.locator("#meta-role-imu_file").input_value() == example["imu_file"]
    assert page.locator("#meta-role-pos_file").input_value() == example["pos_file"]
    assert page.locator("#meta-role-tag_file").input_value() == example["tag_file"]
    assert page.locator("#meta-field-logger_delay_s").input_value() == "0.125"
    assert page.locator("#meta-field-residual_offset").input_value() == "estimate"
    assert page.locator("#meta-field-lever_arm_imu_m-2").input_value() == "-0.65"
    rows = page.locator("#meta-field-mounting_rpy_deg-rows .vec-row")
    assert rows.count() == 2
    got = [[float(rows.nth(i).locator("input").nth(j).input_value()) for j in range(3)]
           for i in range(2)]
    assert got == example["mounting_rpy_deg"]
    for col, idx in example["columns"].items():
        assert page.locator(f"#meta-field-columns-{col}").input_value() == str(idx)
    row = page.locator('tr[data-file="drive_0708.imulog.json"]')
    assert "sent as imulog.json" in row.inner_text()

    page.fill("#rec-name", "drive 0708 (bundle file)")
    page.click("#upload-submit")
    page.wait_for_url(re.compile(r".*#/recordings/[0-9a-f]+$"), timeout=120_000)
    page.wait_for_selector("#solutions, #rec-status .error-box", timeout=300_000)
    assert page.locator("#rec-status .error-box").count() == 0, \
        page.locator("#rec-status").inner_text()
    rec_id = page.url.rsplit("/", 1)[1]

    # stored: the example as imulog.json (nothing replaced, nothing stored as "other")
    rec = httpx.get(f"{server}/api/v1/recordings/{rec_id}", timeout=30).json()
    roles = {f["name"]: f["role"] for f in rec["files"]}
    assert roles["imulog.json"] == "metadata"
    assert roles[example["imu_file"]] == "imu_file" and roles[example["tag_file"]] == "tag_file"
    assert "drive_0708.imulog.json" not in roles
    assert "other" not in {r for n, r in roles.items() if n != "gnss_1934.ubx.tag"}
    stored = httpx.get(f"{server}/api/v1/recordings/{rec_id}/files/imulog.json", timeout=30)
    assert json.loads(stored.content) == example
    # processed with the example's mounting and delay: the offset estimate of the README
    assert abs(rec["report"]["sync"]["residual_offset_s"] + 0.131) < 0.02

    # the solution from the configure form with the example configuration
    page.click('[data-preset="augmented + RTS, 4 s"]')
    card = page.locator(".config-card").last
    card.locator(".cfg-name").fill("drive_0708.config.json")
    assert card.locator(".cfg-model").input_value() == config["model"]
    card.locator(".augmented-settings summary").click()
    for key, value in config["augmented"].items():
        text = ", ".join(str(v) for v in value) if isinstance(value, list) else str(value)
        card.locator(f'[data-key="augmented.{key}"]').fill(text)
    page.click("#start-configs")
    page.wait_for_selector("#configure-form .ok", timeout=30_000)
    sols = httpx.get(f"{server}/api/v1/solutions", params={"recording_id": rec_id},
                     timeout=30).json()["items"]
    mine = [s for s in sols if s["name"] == "drive_0708.config.json"]
    assert len(mine) == 1
    sol = _wait_solution(server, mine[0]["id"])
    assert sol["status"] == "succeeded", sol["error"]
    cfg = sol["config"]
    assert cfg["smoother"] is True and cfg["update"] == config["update"]
    for key, value in config["augmented"].items():
        assert cfg["augmented"][key] == pytest.approx(value), key
    withheld = sol["metrics"]["withheld"]
    # README: drive_0708 at 4 s, augmented + RTS: 0.029 m RMS at the withheld RTK epochs
    assert withheld["fused"]["n_epochs"] > 500
    assert withheld["fused"]["rms_m"] == pytest.approx(0.03, abs=0.01)

    page.goto(f"/#/solutions/{sol['id']}")
    page.wait_for_selector("text=withheld epochs, smoothed or filtered", timeout=60_000)
    shown = page.locator("body").inner_text()
    assert f"{withheld['fused']['rms_m']:.3f} / " in shown
    assert failed == [], failed
    assert not page.errors  # type: ignore[attr-defined]
