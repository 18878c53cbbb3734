"""The dashboard on a 60-minute simulated recording in real Chromium (prints figures; not a test).

    .venv/bin/python scripts/bench_dashboard.py [--runs 3] [--minutes 60]
    .venv/bin/python scripts/bench_dashboard.py --base URL --solution ID   # a running service

Starts the real service (`python -m backend serve`, SQLite, local workers, the built frontend)
on a free loopback port with a temporary data folder, uploads a simulated recording, solves it,
then opens the solution page in Chromium (Playwright, /usr/bin/chromium) ``--runs`` times and
measures, with the Performance API and a long-task observer inside the page:

  * page interactive: navigation start -> every plot drawn and linked (the view's ready mark),
    on a first visit (fresh browser context) and on a repeat visit (bundle cached);
  * a zoom by mouse drag on the north(t) plot: from the mouse release to the coarse view on
    every linked time plot (its x range set, drawn from the data already there), and to the
    full detail (every time plot's traces replaced by the window's data);
  * the longest task during the page load and after the release;
  * bytes on the wire per series response, and the body type (binary or JSON).

Medians over the runs are printed against the targets of the dashboard issue.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import httpx

REPO = Path(__file__).resolve().parents[1]
CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--use-angle=swiftshader",
                 "--enable-unsafe-swiftshader", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run"]
TARGETS = {"interactive_ms": 1000.0, "coarse_ms": 16.7, "detail_ms": 300.0, "long_task_ms": 100.0,
           "series_bytes": 500_000}

INIT_JS = """
window.__longTasks = [];
try {
  new PerformanceObserver((l) => { for (const e of l.getEntries())
    window.__longTasks.push({start: e.startTime, duration: e.duration}); })
    .observe({type: 'longtask', buffered: true});
} catch (e) {}
"""

# Before the drag: note the release time (capture phase, before plotly's own handler), then
# watch every animation frame for the coarse view (every other time plot on the new range) and
# the detail (every time plot's first trace inside the window).
WATCH_JS = """() => {
  const w = {release: null, coarse: null, coarseAll: null, detailOnScreen: null, detail: null,
             range: null};
  window.__zoom = w;
  const plots = () => Array.from(document.querySelectorAll('.time-plots .plot, .diag-plots .plot'))
    .filter((gd) => gd._fullLayout && gd.data && gd.data.length);
  const onScreen = (gd) => { const b = gd.getBoundingClientRect();
    return b.bottom > 0 && b.top < window.innerHeight; };
  window.addEventListener('mouseup', () => { w.release = performance.now(); },
                          {capture: true, once: true});
  const tick = () => {
    const now = performance.now();
    if (w.release !== null) {
      const r = document.querySelector('[data-plot="north"]')._fullLayout.xaxis.range;
      const span = r[1] - r[0];
      w.range = r;
      const onRange = (gd) => { const q = gd._fullLayout.xaxis.range;
        return Math.abs(q[0] - r[0]) < 1e-6 * span && Math.abs(q[1] - r[1]) < 1e-6 * span; };
      const ps = plots();
      if (w.coarse === null && ps.filter(onScreen).every(onRange)) w.coarse = now;
      if (w.coarseAll === null && ps.every(onRange)) w.coarseAll = now;
      const inWindow = (gd) => {
        const x = gd.data[0].x; if (!x || !x.length) return true;
        return x[0] >= r[0] - 0.02 * span && x[x.length - 1] <= r[1] + 0.02 * span;
      };
      if (w.detailOnScreen === null && ps.filter(onScreen).every(inWindow)) w.detailOnScreen = now;
      if (w.detail === null && ps.every(inWindow)) w.detail = now;
    }
    if (w.detail === null || w.coarseAll === null) requestAnimationFrame(tick);
  };
  requestAnimationFrame(tick);
}"""

SERIES_URL_KEYS = ("/series?", "/gps?", "/innovations?", "/series:batch")
SERIES_JS = """(since) => performance.getEntriesByType('resource')
  .filter((e) => /\\/api\\/v1\\/solutions\\/[^/]+\\/(series|gps|innovations)(\\?|:batch)/
                   .test(e.name) && e.startTime >= since)
  .map((e) => ({wire: e.transferSize, decoded: e.decodedBodySize, start: e.startTime,
                end: e.responseEnd}))"""


def free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def wait_job(client: httpx.Client, job_id: str) -> None:
    while (j := client.get(f"/api/v1/jobs/{job_id}").json())["status"] not in (
            "succeeded", "failed", "cancelled"):
        time.sleep(0.3)
    if j["status"] != "succeeded":
        raise SystemExit(f"job {job_id} {j['status']}: {j.get('error')}")


def solve_hour(client: httpx.Client, run: Path) -> str:
    files = [("files", (p.name, p.read_bytes())) for p in sorted(run.iterdir()) if p.is_file()]
    rec = client.post("/api/v1/recordings", files=files, data={"name": "60 min"})
    rec.raise_for_status()
    wait_job(client, rec.json()["job"]["id"])
    sol = client.post(f"/api/v1/recordings/{rec.json()['id']}/solutions",
                      json={"name": "1 s updates", "config": {}}).raise_for_status().json()
    wait_job(client, sol["job"]["id"])
    return str(sol["id"])


def one_run(browser: Any, base: str, sid: str) -> dict[str, float]:
    ctx = browser.new_context(viewport={"width": 1500, "height": 1000}, base_url=base)
    page = ctx.new_page()
    types: list[str] = []
    page.on("response", lambda r: types.append(r.headers.get("content-type", ""))
            if any(k in r.url for k in SERIES_URL_KEYS) else None)
    try:
        page.add_init_script(INIT_JS)
        page.goto(f"/#/solutions/{sid}")
        page.wait_for_selector(".view[data-ready='1']", timeout=300_000)
        ready = page.evaluate("() => performance.getEntriesByName('view-ready').at(-1)"
                              ".startTime")
        load = page.evaluate(SERIES_JS, 0)
        page.wait_for_timeout(500)  # settled
        # the page draws a plot when it comes near the viewport: scroll north(t) there first
        page.locator('[data-plot="north"]').scroll_into_view_if_needed()
        drag = page.locator('[data-plot="north"] .nsewdrag').first
        drag.scroll_into_view_if_needed()
        page.wait_for_timeout(300)
        box = drag.bounding_box()
        assert box is not None
        page.evaluate(WATCH_JS)
        y = box["y"] + box["height"] / 2
        x0, x1 = box["x"] + 0.40 * box["width"], box["x"] + 0.45 * box["width"]
        page.mouse.move(x0, y)
        page.mouse.down()
        page.mouse.move((x0 + x1) / 2, y, steps=4)
        page.mouse.move(x1, y, steps=4)
        page.mouse.up()
        page.wait_for_function("() => window.__zoom.detail !== null"
                               " && window.__zoom.coarseAll !== null", timeout=60_000)
        z = page.evaluate("() => window.__zoom")
        n_drawn, n_on_screen = page.evaluate("""() => {
          const ps = Array.from(document.querySelectorAll('.time-plots .plot, .diag-plots .plot'))
            .filter((gd) => gd._fullLayout);
          const on = ps.filter((gd) => { const b = gd.getBoundingClientRect();
            return b.bottom > 0 && b.top < window.innerHeight; });
          return [ps.length, on.length]; }""")
        zoom = page.evaluate(SERIES_JS, z["release"])
        tasks = page.evaluate("() => window.__longTasks")
        # a repeat visit: the bundle from the HTTP cache (immutable), compiled code cached
        page.goto("about:blank")
        page.goto(f"{base}/#/solutions/{sid}")
        page.wait_for_selector(".view[data-ready='1']", timeout=300_000)
        again = page.evaluate("() => performance.getEntriesByName('view-ready').at(-1)"
                              ".startTime")
    finally:
        ctx.close()
    after = [t["duration"] for t in tasks if t["start"] + t["duration"] >= z["release"]]
    before = [t["duration"] for t in tasks if t["start"] < ready]
    return {
        "interactive_ms": ready,
        "interactive_again_ms": again,
        "coarse_ms": z["coarse"] - z["release"],
        "coarse_all_ms": z["coarseAll"] - z["release"],
        "detail_on_screen_ms": z["detailOnScreen"] - z["release"],
        "detail_ms": z["detail"] - z["release"],
        "n_drawn": n_drawn, "n_on_screen": n_on_screen,
        "long_task_load_ms": max(before, default=0.0),
        "long_task_zoom_ms": max(after, default=0.0),
        "series_bytes": max(e["wire"] for e in load + zoom),
        "load_bytes": sum(e["wire"] for e in load),
        "n_load": len(load), "n_zoom": len(zoom),
        "binary": float(bool(types) and all(t.startswith("application/vnd.fieldrun.series")
                                            for t in types)),
        "window_s": z["range"][1] - z["range"][0],
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--minutes", type=float, default=60.0)
    ap.add_argument("--base", help="a running service (with --solution): no server started")
    ap.add_argument("--solution", help="the solution to open on --base")
    args = ap.parse_args()
    if args.base and args.solution:
        runs = measure(args.base, args.solution, args.runs)
    else:
        runs = serve_and_measure(args.minutes, args.runs)
    report(runs, args.minutes)


def measure(base: str, sid: str, n_runs: int) -> list[dict[str, float]]:
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        try:
            one_run(browser, base, sid)  # warm: the server's column cache
            return [one_run(browser, base, sid) for _ in range(n_runs)]
        finally:
            browser.close()


def serve_and_measure(minutes: float, n_runs: int) -> list[dict[str, float]]:
    if not CHROMIUM.exists():
        raise SystemExit(f"{CHROMIUM} not installed")
    if not (REPO / "frontend" / "dist" / "index.html").is_file():
        raise SystemExit("frontend/dist is not built (make frontend)")
    from fusion.simulate import SimParams, simulate_run

    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp) / "data"
        data.mkdir()
        env = {**os.environ, "DATA_DIR": str(data), "DATABASE_URL": f"sqlite:///{data}/app.db",
               "DEMO": "0", "JOB_BACKEND": "local", "WORKERS": "2", "MAX_UPLOAD_MB": "500",
               "FRONTEND_DIST": str(REPO / "frontend" / "dist"), "OPENBLAS_NUM_THREADS": "1"}
        subprocess.run([sys.executable, "-m", "backend", "migrate"], env=env, cwd=REPO,
                       check=True, capture_output=True)
        port = free_port()
        log = (Path(tmp) / "server.log").open("wb")
        proc = subprocess.Popen([sys.executable, "-m", "backend", "serve", "--host",
                                 "127.0.0.1", "--port", str(port)], env=env, cwd=REPO,
                                stdout=log, stderr=subprocess.STDOUT)
        base = f"http://127.0.0.1:{port}"
        try:
            with httpx.Client(base_url=base, timeout=600) as client:
                for _ in range(300):
                    try:
                        if client.get("/api/v1/health").status_code == 200:
                            break
                    except httpx.HTTPError:
                        time.sleep(0.2)
                run = Path(tmp) / "run"
                simulate_run(run, dataclasses.replace(SimParams(), seed=11,
                                                      duration_s=60.0 * minutes))
                sid = solve_hour(client, run)
            return measure(base, sid, n_runs)
        finally:
            proc.terminate()
            proc.wait(timeout=30)
            log.close()


def report(runs: list[dict[str, float]], minutes: float) -> None:
    med = {k: statistics.median(r[k] for r in runs) for k in runs[0]}
    print(f"dashboard, {minutes:.0f}-min simulated recording, solution page in Chromium "
          f"(median of {len(runs)}; zoom window {med['window_s']:.0f} s; "
          f"{'binary' if med['binary'] else 'JSON'} series)")
    rows = [
        ("page interactive after navigation", med["interactive_ms"], TARGETS["interactive_ms"],
         "ms"),
        ("page interactive, repeat visit", med["interactive_again_ms"],
         TARGETS["interactive_ms"], "ms"),
        ("zoom: coarse view on screen", med["coarse_ms"], TARGETS["coarse_ms"], "ms"),
        ("zoom: coarse view, every plot", med["coarse_all_ms"], TARGETS["coarse_ms"], "ms"),
        ("zoom: full detail on screen", med["detail_on_screen_ms"], TARGETS["detail_ms"], "ms"),
        ("zoom: full detail, every drawn plot", med["detail_ms"], TARGETS["detail_ms"], "ms"),
        ("longest task after release", med["long_task_zoom_ms"], TARGETS["long_task_ms"], "ms"),
        ("longest task during the load", med["long_task_load_ms"], TARGETS["long_task_ms"],
         "ms"),
        ("largest series response (wire)", med["series_bytes"] / 1e3,
         TARGETS["series_bytes"] / 1e3, "kB"),
    ]
    for label, v, target, unit in rows:
        verdict = "ok" if v <= target else f"missed by {v - target:.0f} {unit}"
        print(f"  {label:<36s} {v:8.0f} {unit:<3s} target <= {target:.0f} {unit}   {verdict}")
    print(f"  series requests: {med['n_load']:.0f} on load ({med['load_bytes'] / 1e3:.0f} kB on "
          f"the wire), {med['n_zoom']:.0f} per zoom; {med['n_drawn']:.0f} time plots drawn at the "
          f"zoom, {med['n_on_screen']:.0f} of them on screen")


if __name__ == "__main__":
    main()
