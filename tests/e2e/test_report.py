"""The HTML report opens from a file:// URL in Chromium with no server: every plot is drawn and
no network request is made (plotly.js is inline)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.browser

# JS: per figure, whether plotly drew it (an SVG with at least one trace of data in it)
DRAWN_JS = """() => [...document.querySelectorAll('figure[data-figure]')].map((f) => {
  const gd = f.querySelector('.plotly-graph-div');
  const traces = gd && gd.querySelectorAll('.scatterlayer .trace').length;
  const points = gd && gd.data ? gd.data.reduce((n, t) => n + ((t.x || []).length), 0) : 0;
  return [f.dataset.figure, !!(gd && gd._fullLayout && gd.querySelector('svg.main-svg')),
          traces || 0, points];
})"""


def open_offline(browser, path: Path) -> list[list]:  # type: ignore[no-untyped-def]
    """Open ``path`` from file:// with every non-file request recorded; the figures' states."""
    ctx = browser.new_context(viewport={"width": 1300, "height": 900})
    page = ctx.new_page()
    requests: list[str] = []
    page.on("request", lambda r: requests.append(r.url))
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    try:
        page.goto(path.resolve().as_uri())
        page.wait_for_function("() => window.Plotly && [...document.querySelectorAll("
                               "'.plotly-graph-div')].every((g) => g._fullLayout)",
                               timeout=60_000)
        figs = page.evaluate(DRAWN_JS)
    finally:
        ctx.close()
    assert errors == []
    network = [u for u in requests if not u.startswith(("file://", "data:", "blob:"))]
    assert network == [], network
    return figs  # type: ignore[no-any-return]


def test_cli_report_opens_offline(browser, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    run, out = tmp_path / "run", tmp_path / "out"
    py = sys.executable
    subprocess.run([py, "-m", "fusion.simulate", str(run), "--seed", "3", "--minutes", "5"],
                   check=True, capture_output=True, timeout=300)
    subprocess.run([py, "-m", "fusion", "process", str(run), "--out", str(out), "--truth",
                    str(run / "truth.csv")], check=True, capture_output=True, timeout=600)
    done = subprocess.run([py, "-m", "fusion", "report", str(out)], check=True,
                          capture_output=True, text=True, timeout=300)
    report = out / "report.html"
    assert str(report) in done.stdout
    figs = open_offline(browser, report)
    names = [f[0] for f in figs]
    assert {"trajectory", "north", "east", "heading", "sigma_position"} <= set(names)
    for name, drawn, traces, points in figs:
        assert drawn and traces >= 1 and points > 100, (name, drawn, traces, points)
    html = report.read_text()
    assert "horizontal error RMS, while driving" in html and "Configuration" in html
