"""Benchmark in Chromium on a 60-minute simulated recording: what the solution page transfers
and how long it takes. Asserts the wire size of every series response (a property of what is
requested, not a timing) and prints the timings (they vary with the machine)."""

from __future__ import annotations

import subprocess
import sys
import time

import httpx
import pytest

from tests.e2e.conftest import draw_plots

pytestmark = pytest.mark.browser

LONG_TASKS_JS = """
window.__longTasks = [];
try {
  new PerformanceObserver((l) => { for (const e of l.getEntries())
    window.__longTasks.push({start: e.startTime, duration: e.duration}); })
    .observe({type: 'longtask', buffered: true});
} catch (e) {}
"""

SERIES_URL_KEYS = ("/series?", "/gps?", "/innovations?", "/series:batch")
BINARY_TYPES = ("application/vnd.fieldrun.series", "application/vnd.fieldrun.series-batch")
SERIES_JS = """(since) => performance.getEntriesByType('resource')
  .filter((e) => /\\/api\\/v1\\/solutions\\/[^/]+\\/(series|gps|innovations)(\\?|:batch)/
                   .test(e.name) && e.startTime >= since)
  .map((e) => ({url: e.name, wire: e.transferSize, body: e.encodedBodySize,
                decoded: e.decodedBodySize, start: e.startTime, end: e.responseEnd}))"""


@pytest.fixture(scope="module")
def hour_solution(server: str, tmp_path_factory: pytest.TempPathFactory) -> str:
    run = tmp_path_factory.mktemp("hour") / "run"
    subprocess.run([sys.executable, "-m", "fusion.simulate", str(run), "--seed", "11",
                    "--minutes", "60"], check=True, capture_output=True, timeout=900)
    files = [("files", (p.name, p.read_bytes())) for p in sorted(run.iterdir()) if p.is_file()]
    r = httpx.post(f"{server}/api/v1/recordings", files=files, data={"name": "60 min"},
                   timeout=600)
    assert r.status_code in (201, 202), r.text
    rid = r.json()["id"]
    deadline = time.monotonic() + 900
    while httpx.get(f"{server}/api/v1/recordings/{rid}").json()["status"] in (
            "pending", "processing"):
        assert time.monotonic() < deadline
        time.sleep(1)
    s = httpx.post(f"{server}/api/v1/recordings/{rid}/solutions", timeout=60,
                   json={"name": "cp 1 s", "config": {}}).json()
    while (st := httpx.get(f"{server}/api/v1/solutions/{s['id']}").json()["status"]) in (
            "queued", "running"):
        assert time.monotonic() < deadline
        time.sleep(1)
    assert st == "succeeded"
    return str(s["id"])


def test_solution_page_transfer_and_timing(browser, server: str,  # type: ignore[no-untyped-def]
                                           hour_solution: str) -> None:
    from tests.e2e.conftest import page_of

    with page_of(browser, server, 1500, 1000) as page:
        page.add_init_script(LONG_TASKS_JS)
        page.goto(f"/#/solutions/{hour_solution}")
        page.wait_for_selector(".view[data-ready='1']", timeout=300_000)
        ready_ms = page.evaluate("() => performance.now()")
        load = page.evaluate(SERIES_JS, 0)
        draw_plots(page, "sigma_position", "north")  # drawn when they come near the viewport
        # a zoom: the coarse view at once, then each plot's window at full detail
        t_zoom = page.evaluate("""() => { const t = performance.now();
          document.querySelector('[data-plot="north"]').emit('plotly_relayout',
            {'xaxis.range[0]': 1200, 'xaxis.range[1]': 1500}); return t; }""")
        page.wait_for_function("""() => {
          const d = document.querySelector('[data-plot="sigma_position"]').data[0].x;
          return d[0] >= 1199 && d[d.length - 1] <= 1501;
        }""", timeout=60_000)
        detail_ms = page.evaluate("() => performance.now()") - t_zoom
        zoom = page.evaluate(SERIES_JS, t_zoom)
        long_tasks = page.evaluate("() => window.__longTasks")
        errors = page.errors  # type: ignore[attr-defined]

    assert load and zoom
    biggest = max(e["wire"] for e in load + zoom)
    print(f"\n60-min recording, solution page: ready {ready_ms:.0f} ms after navigation; "
          f"{len(load)} series requests, {sum(e['wire'] for e in load) / 1e6:.2f} MB on the "
          f"wire ({sum(e['decoded'] for e in load) / 1e6:.2f} MB decoded), largest "
          f"{biggest / 1e3:.0f} kB")
    print(f"zoom to 300 s: detail of every plot {detail_ms:.0f} ms after the relayout "
          f"(asked for at once: no wheel turned), {len(zoom)} requests, "
          f"{sum(e['wire'] for e in zoom) / 1e6:.2f} MB on the wire")
    after = [t for t in long_tasks if t["start"] >= t_zoom]
    print(f"long tasks: {len(long_tasks)} in all, longest "
          f"{max((t['duration'] for t in long_tasks), default=0):.0f} ms; after the zoom "
          f"{len(after)}, longest {max((t['duration'] for t in after), default=0):.0f} ms")
    # every plot's overview asked for in batches of at most 8 windows, sent in one task
    assert all(":batch" in e["url"] for e in load + zoom), [e["url"] for e in load + zoom]
    assert len(load) <= 4, len(load)
    assert biggest <= 500_000  # no series response over 0.5 MB on the wire
    assert all(e["wire"] < e["decoded"] for e in load if e["decoded"] > 2000)  # compressed
    assert not errors


SERIES_URL = "**/api/v1/solutions/*/series:batch"
TIME_PLOTS_ON_RANGE_JS = """([a, b]) => [...document.querySelectorAll('.time-plots [data-plot]')]
  .filter((gd) => gd.dataset.plot !== 'north' && gd._fullLayout)
  .filter((gd) => { const r = gd._fullLayout.xaxis.range;
                    return Math.abs(r[0] - a) < 1e-6 && Math.abs(r[1] - b) < 1e-6; })
  .map((gd) => ({plot: gd.dataset.plot, x0: gd.data[0].x[0],
                 x1: gd.data[0].x[gd.data[0].x.length - 1]}))"""


def test_binary_series_and_coarse_view_before_detail(browser, server: str,  # type: ignore[no-untyped-def]
                                                     hour_solution: str) -> None:
    """Every series response the page gets is the binary body; after a zoom the plots on screen
    show the new range from the data they already hold while the window's detail requests are
    still held back, and the detail replaces it once they are let through."""
    from tests.e2e.conftest import page_of

    with page_of(browser, server, 1500, 1000) as page:
        types: dict[str, str] = {}
        page.on("response", lambda r: types.__setitem__(r.url, r.headers.get("content-type", ""))
                if any(k in r.url for k in SERIES_URL_KEYS)
                else None)
        page.goto(f"/#/solutions/{hour_solution}")
        page.wait_for_selector(".view[data-ready='1']", timeout=300_000)
        assert types and all(t in BINARY_TYPES for t in types.values()), types

        held: list = []
        page.route(SERIES_URL, lambda route: held.append(route)
                   if '"t0"' in (route.request.post_data or "") else route.continue_())
        draw_plots(page, "sigma_position", "north")  # drawn when they come near the viewport
        page.evaluate("""() => document.querySelector('[data-plot="north"]').emit(
          'plotly_relayout', {'xaxis.range[0]': 1200, 'xaxis.range[1]': 1500})""")
        page.wait_for_function(f"() => ({TIME_PLOTS_ON_RANGE_JS})([1200, 1500]).length > 0",
                               timeout=30_000)
        coarse = page.evaluate(TIME_PLOTS_ON_RANGE_JS, [1200, 1500])
        page.wait_for_timeout(300)  # the detail requests have been sent (and held)
        assert held, "the zoom asked for no detail"
        # drawn on the new range from the overview: the data still spans the whole hour
        assert all(c["x0"] < 1200 - 60 and c["x1"] > 1500 + 60 for c in coarse), coarse
        for route in held:
            route.continue_()
        page.unroute(SERIES_URL)
        page.wait_for_function("""() => {
          const d = document.querySelector('[data-plot="sigma_position"]').data[0].x;
          return d[0] >= 1199 && d[d.length - 1] <= 1501;
        }""", timeout=60_000)
        assert all(t in BINARY_TYPES for t in types.values()), types
        assert not page.errors  # type: ignore[attr-defined]
