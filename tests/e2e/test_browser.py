"""End to end in Chromium: upload the sample run, process, solve two configurations, look at a
solution and at their comparison; a malformed file shows its error next to the file."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from tests.e2e.conftest import draw_plots

pytestmark = pytest.mark.browser

RUN_FILES = ["run.json", "daq.txt", "calibration.json", "rover1_cp.pos", "rover2_cp.pos",
             "rover1_pr.pos", "rover2_pr.pos", "truth.csv"]

# JS: number of finite points per named trace of a plotly graph div
POINTS_JS = """(sel) => {
  const gd = document.querySelector(sel);
  if (!gd || !gd.data) return null;
  const out = {};
  for (const t of gd.data) {
    const y = Array.from(t.y || []);
    out[t.name] = y.filter((v) => typeof v === 'number' && Number.isFinite(v)).length;
  }
  return out;
}"""


def _points(page, plot: str) -> dict[str, int]:  # type: ignore[no-untyped-def]
    sel = f'[data-plot="{plot}"]'
    page.locator(sel).scroll_into_view_if_needed()  # drawn when it comes near the viewport
    page.wait_for_function(f"() => document.querySelector('{sel}')?.data?.length > 0",
                           timeout=60_000)
    return page.evaluate(POINTS_JS, sel)  # type: ignore[no-any-return]


@pytest.fixture(scope="module")
def recording_url(browser, server: str, sample_dir: Path) -> str:  # type: ignore[no-untyped-def]
    """Upload the sample through the upload page and wait until it is processed."""
    ctx = browser.new_context(base_url=server)
    page = ctx.new_page()
    try:
        page.goto("/#/upload")
        page.set_input_files("#file-input", [str(sample_dir / f) for f in RUN_FILES
                                             if (sample_dir / f).exists()])
        page.wait_for_selector('tr[data-file="daq.txt"]')
        page.fill("#rec-tags", "sample, e2e")
        page.click("#upload-submit")
        page.wait_for_url(re.compile(r".*#/recordings/[0-9a-f]+$"), timeout=120_000)
        url = page.url
        # processing done: the solutions section and the sync report appear
        page.wait_for_selector("#solutions, #rec-status .error-box", timeout=300_000)
        if page.locator("#rec-status .error-box").count():
            pytest.fail("processing failed: " + page.locator("#rec-status").inner_text())
        return url
    finally:
        ctx.close()


def test_list_shows_banner_and_recording(page, recording_url: str) -> None:  # type: ignore[no-untyped-def]
    page.goto("/#/")
    banner = page.locator("#banner")
    banner.wait_for()
    assert "single-user" in banner.inner_text().lower()
    page.wait_for_selector("#rec-table table")
    assert page.locator("#rec-table tbody tr").count() >= 1
    assert "ready" in page.locator("#rec-table tbody tr").first.inner_text()


def test_recording_sync_and_gps_plots(page, recording_url: str) -> None:  # type: ignore[no-untyped-def]
    page.goto(recording_url)
    tr = _points(page, "time_reference")
    assert tr["time reference"] > 1000  # decimated overview of 18 000 samples, pulses kept
    assert "marker" in tr
    q = _points(page, "gps_quality_carrier_phase")
    assert sum(q.values()) > 500  # ~720 epochs of 1 Hz over 12 min, minus outages
    assert not page.errors  # type: ignore[attr-defined]


def _start_three_and_wait(page, recording_url: str) -> tuple[list[str], str]:  # type: ignore[no-untyped-def]
    """cp 1 s (the default card), cp 4 s and augmented + RTS 4 s, started together; returns the
    ids of the two paper-LKF solutions and the id of the augmented one."""
    page.goto(recording_url)
    page.wait_for_selector("#configure-form .config-card")
    page.click('button.preset[data-preset="cp 4 s"]')
    page.click('button.preset[data-preset="augmented + RTS, 4 s"]')
    cards = page.locator("#configure-form .config-card")
    assert cards.count() == 3
    # the augmented card shows its settings (collapsible, defaults filled in); the others hide them
    aug_card = cards.nth(2)
    assert aug_card.locator(".cfg-model").input_value() == "augmented"
    assert aug_card.locator(".cfg-smoother").is_checked()
    assert aug_card.locator("details.augmented-settings").is_visible()
    assert not cards.nth(0).locator("details.augmented-settings").is_visible()
    aug_card.locator("details.augmented-settings summary").click()
    tau = aug_card.locator('[data-key="augmented.acc_bias_tau_s"]')
    assert float(tau.input_value()) > 0
    page.click("#start-configs")
    page.wait_for_selector("#configure-form .ok", timeout=30_000)
    page.wait_for_function(
        "() => document.querySelectorAll("
        "'#solutions-table tr[data-status=\"succeeded\"]').length >= 3",
        timeout=600_000)
    rows = page.eval_on_selector_all(
        '#solutions-table tr[data-status="succeeded"]',
        "rows => rows.map(r => [r.dataset.id, r.innerText])")
    aug = [i for i, text in rows if "augmented" in text]
    lkf = [i for i, text in rows if "augmented" not in text]
    assert len(aug) == 1 and len(lkf) >= 2, rows
    return lkf, aug[0]


def test_solution_and_comparison(  # type: ignore[no-untyped-def]
        page, recording_url: str, screenshot_dir: Path | None) -> None:
    ids, aug_id = _start_three_and_wait(page, recording_url)
    assert len(ids) >= 2

    page.goto(f"/#/solutions/{ids[0]}")
    traj = _points(page, "trajectory")
    # decimated on the server (min/max buckets): hundreds of points, not 18,000
    assert traj["fused (LKF)"] > 500
    assert traj["INS"] > 500
    assert traj["GPS centre"] > 300
    heading = _points(page, "heading")
    assert heading["fused (LKF)"] > 500 and heading["GPS baseline"] > 300
    sigma = _points(page, "sigma_position")
    assert sigma["σ north"] > 500 and sigma["σ east"] > 500
    _points(page, "north")
    _points(page, "sigma_heading")
    # zoom one time plot: the others follow, then the window is re-fetched at full detail
    page.evaluate("""() => document.querySelector('[data-plot="north"]').emit(
        'plotly_relayout', {'xaxis.range[0]': 300, 'xaxis.range[1]': 400})""")
    page.wait_for_function("""() => {
      const r = document.querySelector('[data-plot="heading"]').layout.xaxis.range;
      return r && Math.abs(r[0] - 300) < 1e-6 && Math.abs(r[1] - 400) < 1e-6;
    }""", timeout=10_000)
    # 100 s at 25 Hz = 2500 samples fit under max_points: all of them come back, and each line
    # is drawn with every sample or, above 2.5 per pixel column, with its own minimum
    # and maximum in every pixel column (frontend/src/plots/thin.ts)
    page.wait_for_function("""() => {
      const gd = document.querySelector('[data-plot="sigma_position"]');
      const x = gd.data[0].x;
      const want = 2500 <= 2.5 * gd.clientWidth ? 2400 : 1.5 * gd.clientWidth;
      return x.length >= want && x[0] >= 299 && x[x.length - 1] <= 401;
    }""", timeout=30_000)
    # hovering a time marks the position on the trajectory
    page.evaluate("""() => document.querySelector('[data-plot="east"]').emit(
        'plotly_hover', {points: [{x: 350}]})""")
    page.wait_for_function("""() => {
      const d = document.querySelector('[data-plot="trajectory"]').data;
      return d[d.length - 1].x.length === 1;
    }""", timeout=10_000)
    if screenshot_dir is not None:
        page.wait_for_timeout(500)
        page.screenshot(path=str(screenshot_dir / "solution.png"), full_page=True)

    # the paper's LKF (not smoothed): diagnostics, no forward/bias plots
    page.wait_for_selector("#nis-summary")
    assert page.locator('[data-plot="bias_acc"]').count() == 0
    assert page.locator('[data-plot="forward_minus_smoothed"]').count() == 0
    _check_augmented_solution(page, aug_id, screenshot_dir)

    # compare via the recording page selection
    page.goto(recording_url)
    page.wait_for_selector("#solutions-table")
    for sid in ids[:2]:
        page.check(f'#solutions-table tr[data-id="{sid}"] input[type="checkbox"]')
    page.click("#compare-selected")
    page.wait_for_url(re.compile(r".*#/compare\?ids=.*&baseline=.*"))
    ct = _points(page, "compare_trajectory")
    assert sum(1 for k, v in ct.items() if k != "GPS centre" and v > 500) == 2
    err = _points(page, "compare_error")
    assert len([v for v in err.values() if v > 100]) == 2
    page.wait_for_selector("#metrics-table")
    # the configurations differ in the update interval only: shown by default
    cfg = page.locator("#config-table").inner_text()
    assert "update.every_s" in cfg
    assert "noise.r_position_m" not in cfg
    page.check("#config-all")
    page.wait_for_function("() => document.querySelector('#config-table')"
                           "?.innerText.includes('noise.r_position_m')")
    # relative to baseline: the distance plot appears, baseline itself left out
    page.check("#relative-toggle")
    dist = _points(page, "distance_to_baseline")
    assert len(dist) == 1 and next(iter(dist.values())) > 100
    if screenshot_dir is not None:  # a fresh load of the default view, every plot drawn
        page.goto(f"/#/compare?ids={ids[0]},{ids[1]}&baseline={ids[0]}")
        page.reload()
        page.wait_for_selector(".view[data-ready='1']", timeout=60_000)
        _points(page, "compare_error")
        page.wait_for_timeout(500)
        page.screenshot(path=str(screenshot_dir / "compare.png"), full_page=True)
    # all three: diagnostics and forward-vs-smoothed rows in the metrics table
    page.goto(f"/#/compare?ids={ids[0]},{ids[1]},{aug_id}&baseline={ids[0]}")
    page.wait_for_selector("#metrics-table")
    w2 = page.locator('#metrics-table tr[data-key="diagnostics.sigma_honesty.within_2_sigma"] td')
    assert w2.count() == 3
    assert all(re.match(r"^\d+\.\d+", w2.nth(i).inner_text()) for i in range(3))
    fwd = page.locator('#metrics-table tr[data-key="forward.horizontal_rms_m"] td')
    assert fwd.nth(0).inner_text().startswith("–") and re.match(r"^\d", fwd.nth(2).inner_text())
    model_row = page.locator('#metrics-table tr[data-key="model"]').inner_text()
    assert "augmented / smoothed" in model_row
    assert not page.errors  # type: ignore[attr-defined]


def _check_augmented_solution(page, sol_id: str, screenshot_dir: Path | None) -> None:  # type: ignore[no-untyped-def]
    """Diagnostics panel with numbers, forward vs smoothed traces, bias plots, whiteness bars."""
    page.goto(f"/#/solutions/{sol_id}")
    page.wait_for_selector("#diagnostics #nis-summary")
    ratio = float(page.locator("#nis-summary td[data-value]").first.get_attribute("data-value"))
    assert 0.1 < ratio < 10  # mean NIS / dof of a tuned filter is near 1
    within = [float(page.locator(f'#sigma-honesty tr[data-k="{k}"] td[data-value]')
                    .get_attribute("data-value")) for k in (1, 2, 3)]
    assert 0 < within[0] < within[1] <= within[2] <= 1
    fs = page.locator("#forward-vs-smoothed").inner_text()
    assert "horizontal RMS (m)" in fs
    white = _points(page, "whiteness")
    assert any(k.startswith("north") and v == 5 for k, v in white.items())
    nis = _points(page, "nis")
    assert nis["NIS"] > 50  # 12 min with 4 s updates: ~130 updates
    traj = _points(page, "trajectory")
    assert traj["smoothed (RTS)"] > 500 and traj["forward filter"] > 500
    north = _points(page, "north")
    assert north["forward filter"] > 500
    assert _points(page, "forward_minus_smoothed")["|forward − smoothed|"] > 500
    acc = _points(page, "bias_acc")
    assert acc["b ax"] > 500 and acc["b ay"] > 500
    assert _points(page, "bias_gyro")["b gz"] > 500
    for plot in ("nis", "whiteness", "bias_acc", "forward_minus_smoothed"):
        title = page.evaluate(f"() => document.querySelector('[data-plot=\"{plot}\"]')"
                              ".layout.yaxis.title.text")
        assert re.search(r"\(.+\)", title), (plot, title)  # a unit on every axis
    if screenshot_dir is not None:
        page.wait_for_timeout(500)
        page.screenshot(path=str(screenshot_dir / "solution_augmented.png"), full_page=True)


def test_bad_file_shows_its_error(page, server: str, sample_dir: Path, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    lines = (sample_dir / "daq.txt").read_text().splitlines(keepends=True)
    # drop the last value of the 40th data line: 7 instead of 8 channels
    data_idx = [i for i, ln in enumerate(lines) if ln.strip() and ln.lstrip()[0] not in "#%"]
    bad_i = data_idx[39]
    parts = re.split(r"[\s,;]+", lines[bad_i].strip())
    lines[bad_i] = " ".join(parts[:-1]) + "\n"
    bad = tmp_path / "daq.txt"
    bad.write_text("".join(lines))
    files = [str(bad)] + [str(sample_dir / f) for f in RUN_FILES
                          if f not in ("daq.txt", "truth.csv") and (sample_dir / f).exists()]
    page.goto("/#/upload")
    page.set_input_files("#file-input", files)
    page.click("#upload-submit")
    err = page.locator('tr[data-file="daq.txt"] .error-line')
    err.wait_for(timeout=60_000)
    text = err.inner_text()
    assert f"line {bad_i + 1}" in text
    assert page.locator("#upload-errors .error-box").count() == 1
    assert "#/upload" in page.url


@pytest.fixture(scope="module")
def real_drive_dir() -> Path:
    from field_data import field_data_path

    d = field_data_path("real", "drive_0708")
    if not (d / "imu_1934.csv").is_file():
        pytest.skip(f"real drive recording not found at {d} (shared field data absent)")
    return d


def test_imu_log_form_builds_imulog_json(page, server: str, real_drive_dir: Path) -> None:  # type: ignore[no-untyped-def]
    """Drop an IMU CSV + .pos + .tag (no run.json): the IMU log form appears with the files
    guessed; filled as in docs/real-data.md, the upload is accepted and processed."""
    page.goto("/#/upload")
    page.set_input_files("#file-input", [str(real_drive_dir / f) for f in (
        "imu_1934.csv", "imu_1934.csv.tag", "gnss_1934_sf.pos", "gnss_1934.ubx.tag")])
    # the form of the format the files fit (GET /formats), its roles guessed from the names
    page.wait_for_selector('#meta-form[data-format="imu-log"]')
    assert page.locator("#meta-role-imu_file").input_value() == "imu_1934.csv"
    assert page.locator("#meta-role-pos_file").input_value() == "gnss_1934_sf.pos"
    assert page.locator("#meta-role-tag_file").input_value() == "imu_1934.csv.tag"  # not GNSS
    for col, idx in {"ax": 0, "ay": 1, "az": 2, "gx": 3, "gy": 4, "gz": 5, "tick_ms": 6}.items():
        page.fill(f"#meta-field-columns-{col}", str(idx))
    rows = page.locator("#meta-field-mounting_rpy_deg-rows .vec-row")
    page.click("#meta-field-mounting_rpy_deg-add")
    page.click("#meta-field-mounting_rpy_deg-add")
    for i, v in enumerate((180, 0, 180)):
        rows.nth(0).locator("input").nth(i).fill(str(v))
    for i, v in enumerate((0, -6.79, 5.35)):
        rows.nth(1).locator("input").nth(i).fill(str(v))
    page.fill("#meta-field-logger_delay_s", "0.125")
    page.fill("#meta-field-lever_arm_imu_m-2", "-0.65")
    page.fill("#meta-field-lever_arm_antenna_m-1", "-0.05")
    page.fill("#meta-field-lever_arm_antenna_m-2", "-0.65")
    page.select_option("#meta-field-pitch_compensation", label="attitude")
    page.fill("#rec-name", "drive 0708 (e2e)")
    failed: list[str] = []
    page.on("response", lambda r: failed.append(f"{r.status} {r.url}")
            if "/api/v1/" in r.url and r.status >= 400 else None)
    page.click("#upload-submit")
    page.wait_for_url(re.compile(r".*#/recordings/[0-9a-f]+$"), timeout=120_000)
    page.wait_for_selector("#solutions, #rec-status .error-box", timeout=300_000)
    status = page.locator("#rec-status")
    assert page.locator("#rec-status .error-box").count() == 0, status.inner_text()
    assert "imulog.json" in page.locator("body").inner_text()  # listed among the files
    # the roll/pitch of the attitude levelling are plotted with the IMU channels; the IMU log's
    # time base, its calibration and the processing's notes (the 2-D model's limits) are shown
    page.wait_for_function("() => document.body.innerText.includes('roll and pitch')",
                           timeout=60_000)
    body = page.locator("body").inner_text()
    assert "Time base of the IMU log" in body and "offset estimate vs the GPS course" in body
    assert "rest noise" in body and "mounting check (yaw)" in body
    assert "2-D model" in page.locator("#report-notes").inner_text()
    # the page asks for no column the IMU-log format lacks (no 422 for baseline_error_m),
    # shows no error box and no plot without data
    page.wait_for_selector(".view[data-ready='1']", timeout=60_000)
    assert failed == [], failed
    assert page.locator(".error-box").count() == 0
    # plotly.js is loaded on demand: a plot appended by the page's re-render after processing
    # gets its data a task later, so wait until every plot on the page is drawn
    page.wait_for_function("() => [...document.querySelectorAll('[data-plot]')]"
                           ".every((g) => g._fullLayout)", timeout=60_000)
    empty = page.evaluate("""() => [...document.querySelectorAll('[data-plot]')]
        .filter((g) => !(g.data || []).some((t) => Array.from(t.y || [])
          .some((v) => typeof v === 'number' && isFinite(v))))
        .map((g) => g.dataset.plot)""")
    assert empty == []
    assert page.locator('[data-plot^="baseline_error"]').count() == 0
    assert page.locator('[data-plot="imu_volts"]').count() == 0

    # a solution with the augmented defaults: the page shows the withheld-epoch errors and
    # the settings raised to the rest-phase floors
    import time

    import httpx

    rec_id = page.url.rsplit("/", 1)[1]
    r = httpx.post(f"{server}/api/v1/recordings/{rec_id}/solutions", timeout=30, json={
        "name": "augmented 4 s", "config": {"model": "augmented", "smoother": True,
                                            "update": {"every_s": 4}}})
    assert r.status_code == 202, r.text
    sol_id = r.json()["id"]
    deadline = time.monotonic() + 300
    while (st := httpx.get(f"{server}/api/v1/solutions/{sol_id}").json()["status"]) in (
            "queued", "running"):
        assert time.monotonic() < deadline
        time.sleep(1)
    assert st == "succeeded"
    page.goto(f"/#/solutions/{sol_id}")
    page.wait_for_selector("text=withheld epochs, forward filter", timeout=60_000)
    body = page.locator("body").inner_text()
    assert "raised to the rest-phase floors" in body and "acc_noise_m_s2_sqrt_hz" in body
    # what the scores cover and how the filter was aligned, stated next to the figures; the
    # fused track beats the GNSS alone, so nothing is shown in red
    assert "carrier-phase fixed epochs" in body and "converged" in body
    assert page.locator("#self-checks li.bad").count() == 0
    heading = _points(page, "heading")
    assert [k for k in heading if k.startswith("GPS")] in ([], ["GPS course (single antenna)"])
    assert failed == [], failed
    assert not page.errors  # type: ignore[attr-defined]


def test_sweep_and_autotune(page, server: str, recording_url: str) -> None:  # type: ignore[no-untyped-def]
    """A 2 x 2 grid from the recording page: parallel coordinates, sortable rows, a full
    solution of one row; then a short autotune run with the values found and the likelihood."""
    import httpx

    page.goto(recording_url)
    page.wait_for_selector("#sweep-form .sweep-row", timeout=60_000)
    rows = page.locator("#sweep-form .sweep-row")
    assert rows.count() == 2
    rows.nth(0).locator(".sweep-key").select_option("noise.q_position_m")
    rows.nth(0).locator(".sweep-values").fill("0.5, 50")
    rows.nth(1).locator(".sweep-key").select_option("update.every_s")
    rows.nth(1).locator(".sweep-values").fill("1 4")
    page.fill("#sweep-name", "e2e grid")
    assert page.locator("#sweep-count").inner_text() == "4 configurations"
    page.click("#sweep-start")
    page.wait_for_url(re.compile(r".*#/sweeps/[0-9a-f]+$"), timeout=30_000)
    sweep_id = page.url.rsplit("/", 1)[1]
    page.wait_for_selector("#sweep-table", timeout=180_000)
    assert page.locator("#sweep-table tbody tr").count() == 4
    page.wait_for_function(
        "() => document.querySelector('[data-plot=\"sweep_parcoords\"]')?.data?.length === 1")
    labels = page.evaluate("""() => document.querySelector('[data-plot="sweep_parcoords"]')
        .data[0].dimensions.map((d) => d.label)""")
    assert labels[:2] == ["noise.q_position_m (log)", "update.every_s"]
    assert "horizontal_rms_m" in labels and "heading_rms_deg" in labels

    res = httpx.get(f"{server}/api/v1/sweeps/{sweep_id}").json()["result"]
    got = sorted((r["values"]["noise.q_position_m"], r["values"]["update.every_s"])
                 for r in res["rows"])
    assert got == [(0.5, 1), (0.5, 4), (50, 1), (50, 4)]
    # default order: horizontal RMS ascending; clicking the header reverses it
    rms_sorted = sorted(r["metrics"]["horizontal_rms_m"] for r in res["rows"])
    first = [int(x) for x in page.locator("#sweep-table tbody tr").evaluate_all(
        "(trs) => trs.map((t) => t.dataset.index)")]
    by_index = {r["index"]: r["metrics"]["horizontal_rms_m"] for r in res["rows"]}
    assert [by_index[i] for i in first] == rms_sorted
    page.click("#sweep-table th button[data-col='metrics.horizontal_rms_m']")
    rev = [int(x) for x in page.locator("#sweep-table tbody tr").evaluate_all(
        "(trs) => trs.map((t) => t.dataset.index)")]
    assert [by_index[i] for i in rev] == rms_sorted[::-1]

    # a full solution of the best row
    page.locator(f"#sweep-table tbody tr[data-index='{first[0]}'] input[type=checkbox]").check()
    page.click("#sweep-make-solutions")
    page.wait_for_selector("#sweep-solutions a[href^='#/solutions/']", timeout=30_000)
    sol_name = page.locator("#sweep-solutions a[href^='#/solutions/']").first.inner_text()
    assert sol_name.startswith(f"e2e grid #{first[0]}:")

    # autotune with a handful of evaluations
    page.goto(recording_url)
    page.wait_for_selector("#autotune-start", timeout=60_000)
    assert page.locator("#sweep-list tbody tr").count() >= 1
    page.fill("#autotune-max", "6")
    page.click("#autotune-start")
    page.wait_for_url(re.compile(r".*#/sweeps/[0-9a-f]+$"), timeout=30_000)
    page.wait_for_selector("#autotune-result", timeout=180_000)
    assert page.locator("#autotune-values tbody tr").count() == 4  # paper_lkf default params
    assert "log-likelihood before → after" in page.locator("#autotune-result").inner_text()
    assert not page.errors  # type: ignore[attr-defined]


# --- the comparison tells the truth; IMU-log pages; narrow screens ---------------------------

def _wait_solutions(server: str, ids: list[str], timeout_s: float = 600) -> None:
    import time

    import httpx

    deadline = time.monotonic() + timeout_s
    for sid in ids:
        url = f"{server}/api/v1/solutions/{sid}"
        while (st := httpx.get(url, timeout=30).json()["status"]) in ("queued", "running"):
            assert time.monotonic() < deadline, f"solution {sid} still {st}"
            time.sleep(1)
        assert st == "succeeded", (sid, st)


@pytest.fixture(scope="module")
def solved(server: str, recording_url: str) -> dict[str, str]:
    """Carrier phase every 1 s, pseudorange every 1 s and augmented + RTS every 4 s, by the API."""
    import httpx

    rec_id = recording_url.rsplit("/", 1)[1]
    configs = {"cp": {"update": {"every_s": 1}},
               "pr": {"gps_solution": "pseudorange", "update": {"every_s": 1}},
               "aug": {"model": "augmented", "smoother": True, "update": {"every_s": 4}}}
    r = httpx.post(f"{server}/api/v1/recordings/{rec_id}/solutions:batch", timeout=60, json={
        "configs": [{"name": f"truth {k}", "config": c} for k, c in configs.items()]})
    assert r.status_code == 202, r.text
    ids = dict(zip(configs, (s["id"] for s in r.json()["items"]), strict=True))
    _wait_solutions(server, list(ids.values()))
    return ids


def _trace_values(page, plot: str, axis: str = "y") -> list[list[float]]:  # type: ignore[no-untyped-def]
    _points(page, plot)
    return page.evaluate(  # type: ignore[no-any-return]
        f"""() => document.querySelector('[data-plot="{plot}"]').data
            .filter((t) => !String(t.name).startsWith('_'))
            .map((t) => Array.from(t.{axis})
              .filter((v) => typeof v === 'number' && isFinite(v)))""")


def test_compare_heading_difference_wrapped(page, solved: dict[str, str]) -> None:  # type: ignore[no-untyped-def]
    """Pseudorange minus carrier phase heading: the short way round, no 360 deg spikes."""
    cp, pr = solved["cp"], solved["pr"]
    page.goto(f"/#/compare?ids={cp},{pr}&baseline={cp}")
    (absolute,) = _trace_values(page, "compare_heading")[:1]
    assert min(absolute) < 20 and max(absolute) > 340  # the drive crosses north: headings wrap
    page.goto(f"/#/compare?ids={cp},{pr}&baseline={cp}&rel=1")
    page.wait_for_function("() => document.querySelector('[data-plot=\"compare_heading\"]')"
                           "?.layout?.title?.text?.includes('baseline')")
    (diff,) = _trace_values(page, "compare_heading")
    assert len(diff) > 500
    assert all(-180 < v <= 180 for v in diff)
    diff_sorted = sorted(abs(v) for v in diff)
    assert diff_sorted[len(diff) // 2] < 5  # the two headings agree to degrees, not 360
    assert not page.errors  # type: ignore[attr-defined]


def test_compare_nis_coloured_by_closeness_to_one(page, solved: dict[str, str]) -> None:  # type: ignore[no-untyped-def]
    cp, pr, aug = solved["cp"], solved["pr"], solved["aug"]
    page.goto(f"/#/compare?ids={cp},{pr},{aug}&baseline={cp}")
    row = page.locator('#metrics-table tr[data-key="diagnostics.nis.mean_nis_over_dof"]')
    row.wait_for()
    cells = row.locator("td")
    base = float(cells.nth(0).get_attribute("data-value"))
    for i in (1, 2):
        v = float(cells.nth(i).get_attribute("data-value"))
        verdict = cells.nth(i).locator(".delta").get_attribute("data-verdict")
        expected = "better" if abs(v - 1) < abs(base - 1) else "worse"
        assert verdict == expected, (v, base, verdict)
    # errors stay lower-is-better
    rms = page.locator('#metrics-table tr[data-key="horizontal_rms_m"] td')
    b, v = (float(rms.nth(i).get_attribute("data-value")) for i in (0, 1))
    assert rms.nth(1).locator(".delta").get_attribute("data-verdict") == (
        "better" if v < b else "worse")
    # counts are counts, keys have labels
    upd = page.locator('#metrics-table tr[data-key="n_updates"] td').nth(1).inner_text()
    assert re.fullmatch(r"[\d,]+ \(([+−][\d,]+|±0)\)", upd), upd
    table = page.locator("#metrics-table").inner_text()
    assert "n_scored" not in table and "nis_mean" not in table
    assert "while driving" in table
    assert not page.errors  # type: ignore[attr-defined]


def test_compare_differences_only(page, solved: dict[str, str]) -> None:  # type: ignore[no-untyped-def]
    """Paper LKF vs augmented: the real differences, not the augmented defaults."""
    cp, aug = solved["cp"], solved["aug"]
    page.goto(f"/#/compare?ids={cp},{aug}&baseline={cp}")
    page.wait_for_selector("#config-table")
    keys = page.eval_on_selector_all("#config-table tbody tr", "rs => rs.map(r => r.dataset.key)")
    assert {"model", "smoother", "update.every_s"} <= set(keys)
    assert not any(k.startswith("augmented.") for k in keys), keys
    # parallel coordinates of the chosen solutions: the differing settings, then the metrics
    page.wait_for_function("() => document.querySelector('[data-plot=\"compare_parcoords\"]')"
                           "?.data?.length === 1")
    labels = page.evaluate("""() => document.querySelector('[data-plot="compare_parcoords"]')
        .data[0].dimensions.map((d) => d.label)""")
    assert labels[:3] == ["model", "smoother", "update.every_s"], labels
    assert "horizontal_rms_m" in labels
    page.check("#config-all")
    page.wait_for_function("() => document.querySelector('#config-table')"
                           "?.innerText.includes('augmented.acc_bias_tau_s')")
    assert not page.errors  # type: ignore[attr-defined]


def test_cross_recording_comparison(page, server: str, solved: dict[str, str],  # type: ignore[no-untyped-def]
                                    tmp_path: Path) -> None:
    """A simulated recording against the sample: one GPS time axis, deltas not comparable."""
    import subprocess
    import sys

    import httpx

    run = tmp_path / "sim"
    subprocess.run([sys.executable, "-m", "fusion.simulate", str(run), "--seed", "5",
                    "--minutes", "4"], check=True, capture_output=True, timeout=300)
    files = [("files", (p.name, p.read_bytes())) for p in sorted(run.iterdir()) if p.is_file()]
    r = httpx.post(f"{server}/api/v1/recordings", files=files, data={"name": "sim e2e"},
                   timeout=120)
    assert r.status_code in (201, 202), r.text
    rec_id = r.json()["id"]
    import time

    deadline = time.monotonic() + 300
    while (rec := httpx.get(f"{server}/api/v1/recordings/{rec_id}", timeout=30).json())[
            "status"] in ("pending", "processing"):
        assert time.monotonic() < deadline
        time.sleep(1)
    assert rec["status"] == "ready", rec.get("error")
    s = httpx.post(f"{server}/api/v1/recordings/{rec_id}/solutions", timeout=60,
                   json={"name": "sim cp", "config": {}})
    assert s.status_code == 202, s.text
    sim = s.json()["id"]
    _wait_solutions(server, [sim])
    sample = httpx.get(f"{server}/api/v1/recordings/"
                       + httpx.get(f"{server}/api/v1/solutions/{solved['cp']}").json()[
                           "recording_id"]).json()

    page.goto(f"/#/compare?ids={solved['cp']},{sim}&baseline={solved['cp']}")
    page.wait_for_selector("#cross-recording-note")
    cell = page.locator('#metrics-table tr[data-key="horizontal_rms_m"] td').nth(1)
    assert "other recording" in cell.inner_text()
    assert cell.locator(".better, .worse").count() == 0
    # both on one GPS time axis: each trace starts at its recording's own GPS time
    t0 = min(sample["start_t_gps_s"], rec["start_t_gps_s"])
    xs = _trace_values(page, "compare_error", "x")
    starts = sorted(x[0] for x in xs)
    expected = sorted([sample["start_t_gps_s"] - t0, rec["start_t_gps_s"] - t0])
    for got, want in zip(starts, expected, strict=True):
        assert abs(got - want) < 120, (starts, expected)
    title = page.evaluate("() => document.querySelector('[data-plot=\"compare_error\"]')"
                          ".layout.xaxis.title.text")
    assert "GPS time" in title
    assert not page.errors  # type: ignore[attr-defined]


def test_narrow_screen_360px(browser, server: str, recording_url: str,  # type: ignore[no-untyped-def]
                             solved: dict[str, str]) -> None:
    """At 360 px no page is wider than the screen (wide tables scroll inside their card)."""
    from tests.e2e.conftest import page_of

    rec_path = "/#" + recording_url.split("#", 1)[1]
    with page_of(browser, server, 360, 780) as pg:
        for url in ("/#/", rec_path, f"/#/solutions/{solved['cp']}",
                    f"/#/compare?ids={solved['cp']},{solved['aug']}&baseline={solved['cp']}"):
            pg.goto(url)
            pg.wait_for_selector(".view[data-ready='1']", timeout=120_000)
            draw_plots(pg)
            pg.wait_for_function("() => [...document.querySelectorAll('[data-plot]')]"
                                 ".every((g) => g._fullLayout)", timeout=60_000)
            width = pg.evaluate("() => document.documentElement.scrollWidth")
            assert width <= 361, (url, width)
        # the recording's data before its actions; no sharing UI in the single-user mode
        pg.goto(rec_path)
        pg.wait_for_selector(".view[data-ready='1'] #configure-form", timeout=120_000)
        y = pg.evaluate("""() => {
          const top = (id) => document.getElementById(id)?.closest('section')
            ?.getBoundingClientRect().top ?? null;
          return {gps: top('sec-gps-quality'), cfg: top('sec-configure-new-solutions')};
        }""")
        assert y["gps"] is not None and y["cfg"] is not None and y["gps"] < y["cfg"], y
        assert pg.locator("#sharing *").count() == 0
        assert not pg.errors  # type: ignore[attr-defined]


def test_solution_report_and_exports(browser, server: str, solved: dict[str, str],  # type: ignore[no-untyped-def]
                                     tmp_path: Path) -> None:
    """The page links the HTML report, GeoJSON and KML; the report opens offline."""
    import httpx

    from tests.e2e.conftest import page_of
    from tests.e2e.test_report import open_offline

    with page_of(browser, server, 1500, 1000) as pg:
        pg.goto(f"/#/solutions/{solved['aug']}")
        pg.wait_for_selector("#downloads")
        links = pg.eval_on_selector_all("#downloads a", "as => as.map(a => a.getAttribute('href'))")
    report = next(u for u in links if u.endswith("/report.html"))
    assert any(u.endswith("trajectory.geojson") for u in links)
    assert any(u.endswith("trajectory.kml") for u in links)
    r = httpx.get(f"{server}/{report}", timeout=300)
    assert r.status_code == 200
    path = tmp_path / "solution_report.html"
    path.write_bytes(r.content)
    figs = open_offline(browser, path)
    assert {"trajectory", "north", "heading", "sigma_position", "error", "nis"} <= {
        f[0] for f in figs}
    for name, drawn, traces, points in figs:
        assert drawn and traces >= 1 and points > 10, (name, drawn, traces, points)
    # the comparison's report, linked from the compare page
    cmp_url = (f"{server}/api/v1/comparisons/report.html?solution_ids={solved['cp']},"
               f"{solved['aug']}&baseline_id={solved['cp']}")
    path2 = tmp_path / "comparison_report.html"
    path2.write_bytes(httpx.get(cmp_url, timeout=300).content)
    figs2 = open_offline(browser, path2)
    assert {"compare_trajectory", "compare_err_horizontal_m", "compare_d_heading"} <= {
        f[0] for f in figs2}
    assert all(f[1] and f[2] >= 1 for f in figs2), figs2


def test_time_plots_plotjuggler_habits(page, solved: dict[str, str]) -> None:  # type: ignore[no-untyped-def]
    """Same start range, wheel zoom, one cursor across plots, the zoom window in the URL."""
    sid = solved["cp"]
    page.goto(f"/#/solutions/{sid}")
    page.wait_for_selector(".view[data-ready='1']", timeout=120_000)
    draw_plots(page)
    ranges_js = """() => [...document.querySelectorAll(
          '.time-plots [data-plot], .diag-plots [data-plot]')]
        .map((g) => g._fullLayout.xaxis.range.map((v) => Math.round(v * 1000) / 1000))"""
    ranges = page.evaluate(ranges_js)
    assert len(ranges) >= 6 and all(r == ranges[0] for r in ranges), ranges
    # the mouse wheel zooms a time plot; the others follow
    page.hover('[data-plot="north"] .nsewdrag')
    page.mouse.wheel(0, -400)
    page.wait_for_function("""(w) => {
      const r = document.querySelector('[data-plot="heading"]')._fullLayout.xaxis.range;
      return r[1] - r[0] < 0.98 * w;
    }""", arg=ranges[0][1] - ranges[0][0], timeout=10_000)
    # a zoom window goes into the URL and comes back with it
    page.evaluate("""() => document.querySelector('[data-plot="north"]').emit(
        'plotly_relayout', {'xaxis.range[0]': 120, 'xaxis.range[1]': 180})""")
    page.wait_for_function("() => location.hash.includes('t=120,180')", timeout=10_000)
    page.reload()
    page.wait_for_selector(".view[data-ready='1']", timeout=120_000)
    draw_plots(page)
    page.wait_for_function("""() => {
      const r = document.querySelector('[data-plot="sigma_heading"]')?._fullLayout?.xaxis.range;
      return r && Math.abs(r[0] - 120) < 1e-6 && Math.abs(r[1] - 180) < 1e-6;
    }""", timeout=30_000)
    # one cursor: hovering a time on one plot draws the line on every time plot, with values
    page.evaluate("""() => document.querySelector('[data-plot="east"]').emit(
        'plotly_hover', {points: [{x: 150}]})""")
    shown = page.evaluate("""() => [...document.querySelectorAll('.time-cursor')]
        .filter((c) => !c.hidden && c.dataset.t === '150').length""")
    assert shown >= 6
    readout = page.locator('[data-plot="north"]').locator("xpath=..").locator(".time-readout")
    assert re.search(r"fused \(LKF\) -?\d", readout.inner_text())
    assert not page.errors  # type: ignore[attr-defined]
