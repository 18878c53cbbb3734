"""Self-contained HTML reports of a solution and of a comparison of solutions.

One HTML file with plotly.js inline (no network, opens from ``file://``): the metrics, the
configuration, the paper's figures (Fig. 10/14 trajectory, Fig. 12 north/east over time, heading,
Fig. 13 sigma evolution, errors against the reference, innovations with their 3-sigma band, NIS)
and the filter diagnostics. The figures are made with plotly's Python library from the same
series the service stores (``series``, ``gps``, ``innovations`` tables as column mappings) or
from the CLI's output folder (``fused.csv``, ``ins.csv``, ``metrics.json``).

plotly is imported inside the functions, so importing this module costs nothing.
"""

from __future__ import annotations

import csv
import dataclasses
import datetime as _dt
import html
import json
import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

F64 = npt.NDArray[np.float64]
Columns = Mapping[str, Any]

#: buckets of the min/max decimation per figure (two points per bucket and trace)
BUCKETS = 1500

COLORS = {"ins": "#d62728", "gps": "#2ca02c", "fused": "#1f77b4", "forward": "#17becf",
          "reference": "#7f7f7f", "band": "rgba(127,127,127,0.25)"}
PALETTE = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2",
           "#7f7f7f", "#bcbd22", "#17becf"]

METRICS: list[tuple[str, str, str, float | None]] = [
    # key, label, unit, target (None: lower is better; nan: neutral)
    ("horizontal_rms_m", "horizontal error RMS, while driving", "m", None),
    ("horizontal_p95_m", "horizontal error 95 %, while driving", "m", None),
    ("horizontal_max_m", "horizontal error max, while driving", "m", None),
    ("heading_rms_deg", "heading error RMS, while driving", "deg", None),
    ("velocity_rms_m_s", "velocity error RMS, while driving", "m/s", None),
    ("ins_horizontal_rms_m", "INS alone horizontal RMS, while driving", "m", None),
    ("forward.horizontal_rms_m", "forward filter horizontal RMS, while driving", "m", None),
    ("forward.heading_rms_deg", "forward filter heading RMS, while driving", "deg", None),
    ("withheld.fused.rms_m", "withheld epochs RMS", "m", None),
    ("withheld.fused.max_m", "withheld epochs max", "m", None),
    ("withheld.forward.rms_m", "withheld epochs RMS, forward filter", "m", None),
    ("diagnostics.nis.mean_nis_over_dof", "NIS / dof (1 expected)", "", 1.0),
    ("diagnostics.nis.fraction_outside_95", "NIS outside χ² 95 % (5 % expected)", "%", 5.0),
    ("diagnostics.sigma_honesty.within_1_sigma", "within 1 σ (68.3 % expected)", "%", 68.27),
    ("diagnostics.sigma_honesty.within_2_sigma", "within 2 σ (95.4 % expected)", "%", 95.45),
    ("n_updates", "GPS updates used", "", math.nan),
    ("n_scored", "samples scored (while driving)", "", math.nan),
]
PERCENT = {k for k, _, u, _ in METRICS if u == "%"}


@dataclasses.dataclass
class ReportSolution:
    """One solution as the report needs it; tables are column mappings (name -> 1-D array)."""

    name: str
    config: Mapping[str, Any]
    metrics: Mapping[str, Any]
    series: Columns
    gps: Columns | None = None
    innovations: Columns | None = None
    recording: str = ""
    t0_gps_s: float | None = None


# --- numbers --------------------------------------------------------------------------------

def _at(m: Mapping[str, Any] | None, dotted: str) -> Any:
    cur: Any = m
    for part in dotted.split("."):
        if not isinstance(cur, Mapping) or part not in cur:
            return None
        cur = cur[part]
    return cur


def _metric(m: Mapping[str, Any] | None, key: str) -> float | None:
    v = _at(m, key)
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(float(v)):
        return None
    return 100.0 * float(v) if key in PERCENT else float(v)


def fmt(v: Any, digits: int = 3) -> str:
    """A number for people: counts as counts, others with ``digits`` decimals."""
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return f"{v:,}"
    if isinstance(v, float):
        if not math.isfinite(v):
            return "–"
        if v != 0 and (abs(v) < 1e-3 or abs(v) >= 1e6):
            return f"{v:.2e}"
        return f"{v:.{digits}f}"
    if v is None:
        return "–"
    if isinstance(v, list | tuple) and not v:
        return "none"
    return v if isinstance(v, str) else json.dumps(v)


def _cfg(v: Any) -> str:
    """A configuration value as given (6 significant digits, no rounding to 3 decimals)."""
    if isinstance(v, float) and not isinstance(v, bool):
        return f"{v:.6g}"
    return fmt(v)


def _flatten(obj: Any, prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    if isinstance(obj, Mapping):
        for k, v in obj.items():
            out.update(_flatten(v, f"{prefix}.{k}" if prefix else str(k)))
    elif prefix:
        out[prefix] = obj
    return out


def wrap_deg(d: F64) -> F64:
    """Angle differences to (-180, 180]."""
    w = d - 360.0 * np.floor((d + 180.0) / 360.0)
    return np.where(w == -180.0, 180.0, w)


# --- series ---------------------------------------------------------------------------------

def _col(c: Columns | None, key: str) -> F64 | None:
    if c is None or key not in c:
        return None
    a = np.asarray(c[key], dtype=np.float64).ravel()
    return a if np.isfinite(a).any() else None


def decimate(t: F64, ys: Sequence[F64 | None], buckets: int = BUCKETS) -> npt.NDArray[np.int64]:
    """Row indices keeping the min and max of every column in each of ``buckets`` time buckets."""
    n = t.size
    if n <= 2 * buckets:
        return np.arange(n, dtype=np.int64)
    edges = np.linspace(0, n, buckets + 1).astype(np.int64)
    keep = [np.array([0, n - 1], dtype=np.int64)]
    for y in ys:
        if y is None:
            continue
        lo = np.where(np.isfinite(y), y, np.inf)
        hi = np.where(np.isfinite(y), y, -np.inf)
        keep.append(edges[:-1] + np.array([np.argmin(lo[a:b]) for a, b in
                                           zip(edges[:-1], edges[1:], strict=True)]))
        keep.append(edges[:-1] + np.array([np.argmax(hi[a:b]) for a, b in
                                           zip(edges[:-1], edges[1:], strict=True)]))
    return np.unique(np.concatenate(keep))


def _gap_at_wraps(x: F64, y: F64) -> tuple[F64, F64]:
    """Insert NaN between samples whose heading jumps by more than 180 deg (no sweeping lines)."""
    if y.size < 2:
        return x, y
    jump = np.flatnonzero(np.abs(np.diff(y)) > 180.0)
    if jump.size == 0:
        return x, y
    xm = (x[jump] + x[jump + 1]) / 2
    return np.insert(x, jump + 1, xm), np.insert(y, jump + 1, np.nan)


def _list(a: F64) -> list[float | None]:
    return [None if not math.isfinite(v) else round(float(v), 6) for v in a]


# --- figures --------------------------------------------------------------------------------

@dataclasses.dataclass
class Figure:
    name: str
    title: str
    covers: str
    fig: Any


def _layout(title: str, x: str, y: str, covers: str, height: int = 360) -> dict[str, Any]:
    text = f"{html.escape(title)}<br><sub>{html.escape(covers)}</sub>" if covers else title
    return {"title": {"text": text, "font": {"size": 14}}, "xaxis": {"title": {"text": x}},
            "yaxis": {"title": {"text": y}}, "height": height, "template": "plotly_white",
            "margin": {"l": 60, "r": 20, "t": 70 if covers else 40, "b": 50},
            "legend": {"orientation": "h", "y": -0.22}, "hovermode": "closest"}


def _line(go: Any, name: str, x: F64, y: F64, color: str, *, markers: bool = False,
          dash: str = "solid", visible: bool | str = True) -> Any:
    if markers:
        return go.Scatter(x=_list(x), y=_list(y), name=name, mode="markers",
                          marker={"color": color, "size": 3}, visible=visible)
    return go.Scatter(x=_list(x), y=_list(y), name=name, mode="lines", visible=visible,
                      line={"color": color, "width": 1.5, "dash": dash})


def _time_axis(t0: float) -> str:
    return f"t − t₀ (s), t₀ = GPS {_gps_label(t0)}"


def _gps_label(t_gps_s: float) -> str:
    week = int(t_gps_s // 604800)
    return f"week {week} {t_gps_s - 604800 * week:.1f} s"


def solution_figures(s: ReportSolution) -> list[Figure]:
    """The paper's figures and the diagnostics plots of one solution (plotly Figures)."""
    import plotly.graph_objects as go

    ser, gps, inn = s.series, s.gps, s.innovations
    t_abs = _col(ser, "t_gps_s")
    if t_abs is None:
        return []
    t0 = s.t0_gps_s if s.t0_gps_s is not None else float(t_abs[0])
    smoothed = _col(ser, "forward_north_m") is not None
    fused_name = "smoothed (RTS)" if smoothed else "fused"
    out: list[Figure] = []

    def pick(keys: Iterable[str]) -> tuple[F64, dict[str, F64]]:
        cols = {k: c for k in keys if (c := _col(ser, k)) is not None}
        idx = decimate(t_abs, list(cols.values()))
        return t_abs[idx] - t0, {k: v[idx] for k, v in cols.items()}

    g_t = _col(gps, "t_gps_s")
    every = "every IMU sample, standstill included"

    # Fig. 10/14: x/y trajectory
    t, c = pick(["ins_north_m", "ins_east_m", "fused_north_m", "fused_east_m", "forward_north_m",
                 "forward_east_m", "ref_north_m", "ref_east_m"])
    fig = go.Figure()
    if "ins_east_m" in c:
        fig.add_trace(_line(go, "INS", c["ins_east_m"], c["ins_north_m"], COLORS["ins"]))
    if g_t is not None and _col(gps, "east_m") is not None:
        fig.add_trace(_line(go, "GPS centre", _col(gps, "east_m"), _col(gps, "north_m"),  # type: ignore[arg-type]
                            COLORS["gps"], markers=True))
    if "ref_east_m" in c:
        fig.add_trace(_line(go, "reference", c["ref_east_m"], c["ref_north_m"],
                            COLORS["reference"], dash="dot", visible="legendonly"))
    if "forward_east_m" in c:
        fig.add_trace(_line(go, "forward filter", c["forward_east_m"], c["forward_north_m"],
                            COLORS["forward"], dash="dash"))
    if "fused_east_m" in c:
        fig.add_trace(_line(go, fused_name, c["fused_east_m"], c["fused_north_m"],
                            COLORS["fused"]))
    lay = _layout("x/y trajectory (Fig. 10/14)", "east (m)", "north (m)", "the whole run", 560)
    lay["yaxis"]["scaleanchor"] = "x"
    fig.update_layout(lay)
    out.append(Figure("trajectory", "x/y trajectory", "the whole run", fig))

    # Fig. 12: north(t), east(t)
    for comp in ("north", "east"):
        t, c = pick([f"ins_{comp}_m", f"fused_{comp}_m", f"forward_{comp}_m"])
        fig = go.Figure()
        if f"ins_{comp}_m" in c:
            fig.add_trace(_line(go, "INS", t, c[f"ins_{comp}_m"], COLORS["ins"]))
        if g_t is not None and (gy := _col(gps, f"{comp}_m")) is not None:
            fig.add_trace(_line(go, "GPS", g_t - t0, gy, COLORS["gps"], markers=True))
        if f"forward_{comp}_m" in c:
            fig.add_trace(_line(go, "forward filter", t, c[f"forward_{comp}_m"],
                                COLORS["forward"], dash="dash"))
        if f"fused_{comp}_m" in c:
            fig.add_trace(_line(go, fused_name, t, c[f"fused_{comp}_m"], COLORS["fused"]))
        fig.update_layout(_layout(f"{comp}(t) (Fig. 12)", _time_axis(t0), f"{comp} (m)", every))
        out.append(Figure(comp, f"{comp}(t)", every, fig))

    # heading
    t, c = pick(["ins_heading_deg", "fused_heading_deg", "forward_heading_deg"])
    fig = go.Figure()
    for key, name, color, dash in (("ins_heading_deg", "INS", COLORS["ins"], "solid"),
                                   ("forward_heading_deg", "forward filter", COLORS["forward"],
                                    "dash"),
                                   ("fused_heading_deg", fused_name, COLORS["fused"], "solid")):
        if key in c:
            fig.add_trace(_line(go, name, *_gap_at_wraps(t, c[key]), color, dash=dash))
    if g_t is not None and (gh := _col(gps, "heading_deg")) is not None:
        two = _col(gps, "ant2_east_m") is not None
        fig.add_trace(_line(go, "GPS baseline" if two else "GPS course (single antenna)",
                            g_t - t0, gh, COLORS["gps"], markers=True))
    fig.update_layout(_layout("heading ψ(t)", _time_axis(t0), "ψ (deg)", every))
    out.append(Figure("heading", "heading", every, fig))

    # Fig. 13: sigmas
    for kind, keys, unit in (("position", ["sd_north_m", "sd_east_m"], "m"),
                             ("velocity", ["sd_v_north_m_s", "sd_v_east_m_s"], "m/s"),
                             ("heading", ["sd_heading_deg"], "deg")):
        t, c = pick(keys)
        if not c:
            continue
        fig = go.Figure()
        for i, (k, v) in enumerate(c.items()):
            label = "σ " + k.removeprefix("sd_").rsplit("_", 1 if unit == "m" else 2)[0]
            label = label.replace("_", " ").replace(" heading", " ψ")
            fig.add_trace(_line(go, label, t, v, PALETTE[i]))
        covers = "the filter's own σ (square roots of the covariance diagonal)"
        fig.update_layout(_layout(f"σ {kind} (Fig. 13)", _time_axis(t0), f"σ ({unit})", covers))
        out.append(Figure(f"sigma_{kind}", f"σ {kind}", covers, fig))

    # errors against the reference
    t, c = pick(["err_horizontal_m", "err_heading_deg"])
    m = s.metrics
    if "err_horizontal_m" in c:
        fig = go.Figure([_line(go, "horizontal error", t, c["err_horizontal_m"],
                               COLORS["fused"])])
        covers = (f"{every}; while driving (the metrics): RMS "
                  f"{fmt(_metric(m, 'horizontal_rms_m'))} m, max "
                  f"{fmt(_metric(m, 'horizontal_max_m'))} m")
        fig.update_layout(_layout(f"horizontal error vs {m.get('reference', 'reference')}",
                                  _time_axis(t0), "error (m)", covers))
        out.append(Figure("error", "horizontal error", covers, fig))
    if "err_heading_deg" in c:
        fig = go.Figure([_line(go, "heading error", t, c["err_heading_deg"], COLORS["fused"])])
        covers = (f"{every}; while driving (the metrics): RMS "
                  f"{fmt(_metric(m, 'heading_rms_deg'))} deg")
        fig.update_layout(_layout("heading error vs reference", _time_axis(t0),
                                  "ψ error (deg)", covers))
        out.append(Figure("heading_error", "heading error", covers, fig))

    # innovations with +-3 sigma, NIS
    it = _col(inn, "t_gps_s")
    if it is not None:
        for comp, unit in (("north_m", "m"), ("east_m", "m"), ("heading_deg", "deg")):
            y = _col(inn, f"innov_{comp}")
            if y is None:
                continue
            sd = _col(inn, f"sd_innov_{comp}")
            fig = go.Figure()
            x = it - t0
            if sd is not None:
                fig.add_trace(go.Scatter(x=_list(x), y=_list(-3 * sd), mode="lines",
                                         line={"width": 0.5, "color": COLORS["band"]},
                                         showlegend=False, hoverinfo="skip"))
                fig.add_trace(go.Scatter(x=_list(x), y=_list(3 * sd), mode="lines",
                                         name="±3σ", fill="tonexty",
                                         line={"width": 0.5, "color": COLORS["band"]},
                                         fillcolor=COLORS["band"]))
            fig.add_trace(_line(go, "innovation", x, y, COLORS["fused"], markers=True))
            label = comp.rsplit("_", 1)[0]
            covers = "every GPS update the filter used"
            fig.update_layout(_layout(f"innovation {label}", _time_axis(t0),
                                      f"{label} ({unit})", covers))
            out.append(Figure(f"innovation_{comp}", f"innovation {label}", covers, fig))
        nis = _col(inn, "nis")
        dof = _col(inn, "dof")
        if nis is not None:
            from fusion.evaluation.metrics import chi2_ppf

            fig = go.Figure()
            x = it - t0
            if dof is not None:
                d = np.where(np.isfinite(dof) & (dof > 0), dof, np.nan)
                fig.add_trace(_line(go, "χ² 97.5 %", x, chi2_ppf(0.975, d), COLORS["reference"],
                                    dash="dash"))
                fig.add_trace(_line(go, "χ² 2.5 %", x, chi2_ppf(0.025, d), COLORS["reference"],
                                    dash="dot"))
            fig.add_trace(_line(go, "NIS", x, nis, COLORS["fused"], markers=True))
            lay = _layout("NIS vs χ²(dof) 95 %", _time_axis(t0), "NIS (dimensionless)",
                          "every GPS update the filter used")
            lay["yaxis"]["type"] = "log"
            fig.update_layout(lay)
            out.append(Figure("nis", "NIS", "every GPS update the filter used", fig))
    return out


def comparison_figures(sols: Sequence[ReportSolution], baseline: int = 0) -> list[Figure]:
    """Overlaid trajectories and errors, heading differences to the baseline (wrapped)."""
    import plotly.graph_objects as go

    starts = [float(t[0]) for s in sols if (t := _col(s.series, "t_gps_s")) is not None]
    if not starts:
        return []
    t0 = min(starts)
    cross = len({s.recording for s in sols}) > 1
    xtitle = ("GPS time − t₀ of the earliest recording (s)" if cross else "t − t₀ (s)") + \
        f", t₀ = GPS {_gps_label(t0)}"
    base = sols[baseline]
    bt = _col(base.series, "t_gps_s")
    out: list[Figure] = []

    traj = go.Figure()
    figs: dict[str, Any] = {k: go.Figure() for k in ("err_horizontal_m", "err_heading_deg",
                                                     "d_heading", "sd_north_m")}
    for i, s in enumerate(sols):
        t = _col(s.series, "t_gps_s")
        if t is None:
            continue
        color = PALETTE[i % len(PALETTE)]
        keys = ["fused_north_m", "fused_east_m", "err_horizontal_m", "err_heading_deg",
                "sd_north_m", "fused_heading_deg"]
        cols = {k: _col(s.series, k) for k in keys}
        idx = decimate(t, list(cols.values()))
        x = t[idx] - t0
        c = {k: v[idx] for k, v in cols.items() if v is not None}
        if "fused_east_m" in c:
            traj.add_trace(_line(go, s.name, c["fused_east_m"], c["fused_north_m"], color))
        for k in ("err_horizontal_m", "err_heading_deg", "sd_north_m"):
            if k in c:
                figs[k].add_trace(_line(go, s.name, x, c[k], color))
        bh = _col(base.series, "fused_heading_deg")
        if i != baseline and "fused_heading_deg" in c and bt is not None and bh is not None:
            unwrapped = np.degrees(np.unwrap(np.radians(np.nan_to_num(bh))))
            inside = (t[idx] >= bt[0]) & (t[idx] <= bt[-1])
            d = np.where(inside, wrap_deg(c["fused_heading_deg"] - np.interp(t[idx], bt,
                                                                             unwrapped)), np.nan)
            figs["d_heading"].add_trace(_line(go, s.name, *_gap_at_wraps(x, d), color))
    lay = _layout("x/y trajectories", "east (m)", "north (m)",
                  "each solution's estimate (smoothed when RTS is on)", 560)
    lay["yaxis"]["scaleanchor"] = "x"
    traj.update_layout(lay)
    out.append(Figure("compare_trajectory", "trajectories", "", traj))
    every = "every IMU sample, standstill included (the metrics score driving only)"
    for key, title, unit, covers in (
            ("err_horizontal_m", "horizontal error vs reference", "m", every),
            ("err_heading_deg", "heading error vs reference", "deg", every),
            ("d_heading", f"heading − baseline ({base.name}), wrapped to (−180, 180]", "deg",
             "where the solutions overlap in time"),
            ("sd_north_m", "σ north", "m", "the filter's own σ")):
        fig = figs[key]
        if not fig.data:
            continue
        fig.update_layout(_layout(title, xtitle, f"{title.split(' vs')[0]} ({unit})", covers))
        out.append(Figure(f"compare_{key}", title, covers, fig))
    return out


# --- HTML -----------------------------------------------------------------------------------

CSS = """
body { font-family: system-ui, sans-serif; margin: 0 auto; max-width: 1200px; padding: 1rem;
       color: #1d2430; }
h1 { font-size: 1.5rem; } h2 { font-size: 1.15rem; margin-top: 2rem; }
table { border-collapse: collapse; font-size: 0.9rem; margin: 0.5rem 0; }
th, td { border-bottom: 1px solid #d5dbe4; padding: 0.25rem 0.6rem; text-align: left;
         vertical-align: top; }
th { font-weight: 500; color: #5a6577; }
.scroll { overflow-x: auto; }
.better { color: #1e7a34; } .worse { color: #b3261e; } .muted { color: #5a6577; }
figure { margin: 0 0 1rem; }
pre { font-size: 0.8rem; overflow: auto; background: #f5f7fa; padding: 0.5rem; }
"""


def _table(rows: Iterable[Sequence[Any]], head: Sequence[str] | None = None,
           cls: str = "") -> str:
    out = [f'<div class="scroll"><table class="{cls}">']
    if head:
        out.append("<thead><tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in head)
                   + "</tr></thead>")
    out.append("<tbody>")
    for r in rows:
        cells = [f"<th>{html.escape(str(r[0]))}</th>"]
        cells += [f"<td>{c if isinstance(c, _Raw) else html.escape(str(c))}</td>" for c in r[1:]]
        out.append("<tr>" + "".join(cells) + "</tr>")
    out.append("</tbody></table></div>")
    return "".join(out)


class _Raw(str):
    """HTML already escaped."""


def _figures_html(figs: Sequence[Figure]) -> str:
    import plotly.io as pio

    parts = []
    for f in figs:
        div = pio.to_html(f.fig, full_html=False, include_plotlyjs=False,
                          div_id=f"fig-{f.name}", config={"displaylogo": False,
                                                          "responsive": True})
        parts.append(f'<figure data-figure="{html.escape(f.name)}">{div}</figure>')
    return "\n".join(parts)


def _page(title: str, body: str) -> str:
    from plotly.offline import get_plotlyjs

    made = _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC")
    return (f'<!doctype html>\n<html lang="en"><head><meta charset="utf-8">'
            f'<meta name="viewport" content="width=device-width, initial-scale=1">'
            f"<title>{html.escape(title)}</title><style>{CSS}</style>"
            f"<script>{get_plotlyjs()}</script></head><body>"
            f"<h1>{html.escape(title)}</h1><p class=\"muted\">made {made} by fieldrun; "
            f"self-contained: opens offline</p>{body}</body></html>\n")


def _metrics_rows(m: Mapping[str, Any]) -> list[tuple[str, str]]:
    rows = []
    for key, label, unit, _ in METRICS:
        v = _at(m, key) if key.startswith("n_") else _metric(m, key)
        if v is None:
            continue
        rows.append((label, f"{fmt(v, 3 if unit != '%' else 1)}{' ' + unit if unit else ''}"))
    for key, label in (("reference", "reference"), ("model", "model"), ("estimate", "estimate")):
        if isinstance(m.get(key), str):
            rows.append((label, str(m[key]).replace("_", " ")))
    return rows


def _diagnostics_html(m: Mapping[str, Any]) -> str:
    d = m.get("diagnostics")
    if not isinstance(d, Mapping):
        return ""
    parts = []
    nis = d.get("nis")
    if isinstance(nis, Mapping):
        parts.append(_table([
            ("updates", fmt(nis.get("n"))),
            ("mean NIS / mean dof (1 expected)", fmt(nis.get("mean_nis_over_dof"))),
            ("outside χ² 95 % (5 % expected)",
             fmt(100 * nis["fraction_outside_95"], 1) + " %"
             if isinstance(nis.get("fraction_outside_95"), float) else "–"),
        ], cls="nis"))
    sh = d.get("sigma_honesty")
    if isinstance(sh, Mapping):
        rows = []
        for k, exp in ((1, 68.27), (2, 95.45), (3, 99.73)):
            v = sh.get(f"within_{k}_sigma")
            rows.append((f"within {k} σ", fmt(100 * v, 1) + " %" if isinstance(v, float)
                         else "–", f"{exp} %"))
        parts.append("<p>Sigma honesty: position error inside k σ of the filter</p>"
                     + _table(rows, ["", "observed", "expected (Gaussian)"]))
    for side in ("north", "east"):
        w = d.get(f"whiteness_{side}")
        if isinstance(w, Mapping) and isinstance(w.get("autocorr"), list):
            ac = ", ".join(fmt(float(x), 2) for x in w["autocorr"][:5] if x is not None)
            parts.append(f"<p>Whiteness of the {side} innovations: lag 1-5 autocorrelation "
                         f"{html.escape(ac)} (bound ±{fmt(w.get('bound_95'), 2)})</p>")
    return "<h2>Filter diagnostics</h2>" + "".join(parts) if parts else ""


def solution_report(s: ReportSolution, notes: Sequence[str] = ()) -> str:
    """The self-contained HTML report of one solution."""
    m = s.metrics
    body = []
    if s.recording:
        body.append(f"<p>recording {html.escape(s.recording)}</p>")
    body += [f"<p>{html.escape(n)}</p>" for n in notes]
    body.append("<h2>Metrics</h2>" + _table(_metrics_rows(m), cls="metrics"))
    if isinstance(m.get("note"), str):
        body.append(f'<p class="muted">{html.escape(m["note"])}</p>')
    body.append(_diagnostics_html(m))
    outs = m.get("outages")
    if isinstance(outs, list) and outs:
        t0 = s.t0_gps_s or 0.0
        body.append("<h2>Outages</h2>" + _table(
            [(o.get("kind", "outage"), fmt((o.get("start_t_gps_s") or 0) - t0, 1),
              fmt(o.get("duration_s"), 1), fmt(o.get("max_error_m")), fmt(o.get("end_error_m")))
             for o in outs if isinstance(o, Mapping)],
            ["kind", "start t − t₀ (s)", "duration (s)", "max error (m)", "end error (m)"]))
    body.append("<h2>Configuration</h2>" + _table(
        [(k, _cfg(v)) for k, v in sorted(_flatten(s.config).items())], cls="config"))
    body.append("<h2>Figures</h2>" + _figures_html(solution_figures(s)))
    return _page(f"Solution report: {s.name}", "".join(body))


def comparison_report(sols: Sequence[ReportSolution], baseline: int = 0) -> str:
    """The self-contained HTML report of a comparison: metrics with deltas, configuration
    differences and overlaid figures."""
    if not sols:
        raise ValueError("a comparison needs at least one solution")
    base = sols[baseline]
    cross = len({s.recording for s in sols}) > 1
    body = []
    if cross:
        body.append("<p><strong>Solutions of different recordings:</strong> one GPS time axis; "
                    "metric deltas across recordings are not comparable and are not "
                    "coloured.</p>")
    head = ["metric"] + [f"{s.name}{' (baseline)' if i == baseline else ''}"
                         for i, s in enumerate(sols)]
    rows: list[list[Any]] = []
    if cross:
        rows.append(["recording", *[s.recording for s in sols]])
    for key, label, unit, target in METRICS:
        vals = [_metric(s.metrics, key) for s in sols]
        if all(v is None for v in vals):
            continue
        b = vals[baseline]
        row: list[Any] = [f"{label}{f' ({unit})' if unit else ''}"]
        for i, v in enumerate(vals):
            text = html.escape(fmt(int(v) if v is not None and key.startswith("n_") else v))
            if i != baseline and v is not None and b is not None:
                if cross and sols[i].recording != base.recording:
                    text += ' <span class="muted">(other recording)</span>'
                else:
                    verdict = _verdict(v, b, target)
                    d = v - b
                    text += (f' <span class="{verdict}">({"+" if d > 0 else "−" if d < 0 else "±"}'
                             f"{html.escape(fmt(abs(d)))})</span>")
            row.append(_Raw(text))
        rows.append(row)
    body.append("<h2>Metrics</h2>" + _table(rows, head, cls="metrics"))
    flat = [_flatten(s.config) for s in sols]
    keys = sorted(set().union(*flat))
    diff = [[k, *[_cfg(f.get(k)) for f in flat]] for k in keys
            if len({json.dumps(f.get(k), sort_keys=True) for f in flat}) > 1]
    body.append("<h2>Configuration differences</h2>"
                + (_table(diff, ["key", *[s.name for s in sols]], cls="config")
                   if diff else "<p>The configurations are identical.</p>"))
    body.append("<h2>Figures</h2>" + _figures_html(comparison_figures(sols, baseline)))
    return _page("Comparison report: " + ", ".join(s.name for s in sols), "".join(body))


def _verdict(v: float, b: float, target: float | None) -> str:
    if target is not None and math.isnan(target):
        return ""
    if target is None:
        return "better" if v < b else "worse" if v > b else ""
    dv, db = abs(v - target), abs(b - target)
    return "better" if dv < db else "worse" if dv > db else ""


# --- the CLI's output folder ----------------------------------------------------------------

def _read_csv(path: Path) -> dict[str, F64]:
    with path.open(newline="") as fh:
        r = csv.reader(fh)
        head = next(r)
        rows = [[float(x) if x else math.nan for x in row] for row in r]
    a = np.asarray(rows, dtype=np.float64).reshape(-1, len(head))
    return {h: a[:, i] for i, h in enumerate(head)}


def from_out_dir(out_dir: Path) -> ReportSolution:
    """A ReportSolution from ``python -m fusion process``'s output folder."""
    out_dir = Path(out_dir)
    metrics = json.loads((out_dir / "metrics.json").read_text())
    fused = _read_csv(out_dir / "fused.csv")
    ins = _read_csv(out_dir / "ins.csv")
    t = fused["gps_week"] * 604800.0 + fused["gps_sow"]
    series: dict[str, F64] = {"t_gps_s": t}
    for src, prefix in ((fused, "fused"), (ins, "ins")):
        for k in ("north_m", "east_m", "v_north_m_s", "v_east_m_s", "heading_deg"):
            series[f"{prefix}_{k}"] = src[k]
    for k in ("sd_north_m", "sd_east_m", "sd_heading_deg"):
        series[k] = fused[k]
    config = metrics.pop("config", {})
    return ReportSolution(name=out_dir.name, config=config, metrics=metrics, series=series,
                          t0_gps_s=float(t[0]) if t.size else None)


def write_out_dir_report(out_dir: Path, dest: Path | None = None) -> Path:
    """Write ``report.html`` (or ``dest``) for a CLI output folder; returns its path."""
    out_dir = Path(out_dir)
    s = from_out_dir(out_dir)
    notes = []
    gps_doc = out_dir / "gps.json"
    if gps_doc.is_file():
        g = json.loads(gps_doc.read_text())
        for kind, info in g.items():
            if isinstance(info, Mapping):
                notes.append(f"GPS {kind.replace('_', ' ')}: {fmt(info.get('epochs'))} epochs, "
                             f"{fmt(info.get('n_fixed'))} fixed, "
                             f"{len(info.get('outages') or [])} outages")
    sync_doc = out_dir / "sync.json"
    if sync_doc.is_file():
        sy = json.loads(sync_doc.read_text())
        if isinstance(sy.get("daq_clock_ppm"), float):
            notes.append(f"DAQ clock {sy['daq_clock_ppm']:.2f} ppm, leap seconds "
                         f"{fmt(sy.get('gps_minus_utc_s'))} s")
    dest = dest or out_dir / "report.html"
    dest.write_text(solution_report(s, notes), encoding="utf-8")
    return dest


__all__ = ["ReportSolution", "comparison_report", "decimate", "from_out_dir",
           "solution_figures", "solution_report", "write_out_dir_report", "wrap_deg"]
