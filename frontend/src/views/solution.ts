/**
 * One solution: trajectory (Fig. 10/14), north(t)/east(t) (Fig. 12), heading, sigmas (Fig. 13),
 * innovations with +-3 sigma, error vs reference. Time plots share one axis; hovering a time marks
 * the position on the trajectory; zooming re-fetches the window at full detail.
 */
import Plotly from 'plotly.js-gl2d-dist-min';
import { api } from '../api/client';
import type { Solution } from '../api/types';
import {
  componentSpec, errorSpec, headingErrorSpec, headingSpec, INNOV_COMPONENTS, innovationSpec,
  positionAt, sigmaSpec, trajectorySpec, type SolutionData,
} from '../plots/solution';
import type { PlotSpec } from '../plots/types';
import { fmt } from '../plots/util';
import { clear, errorBox, fmtDate, h } from '../ui/dom';
import { PlotPanel } from '../ui/plot';
import { TimeLink, type Range } from '../ui/linked';
import { currentTheme, onThemeChange } from '../ui/theme';
import { kvTable, section, showError, statusBadge } from './common';
import { watchJob } from './jobwatch';

const MAX_POINTS = 4000;

export async function loadSolutionData(sol: Solution, t0: number, r: Range, withGps = true): Promise<SolutionData> {
  const q = { max_points: MAX_POINTS, ...(r ? { t0: r[0] + t0, t1: r[1] + t0 } : {}) };
  const [series, gps, innovations] = await Promise.all([
    api.solutionSeries(sol.id, 'series', q),
    withGps ? api.solutionSeries(sol.id, 'gps', q).catch(() => null) : Promise.resolve(null),
    api.solutionSeries(sol.id, 'innovations', q).catch(() => null),
  ]);
  return { series, gps, innovations, t0_gps_s: t0 };
}

export function metricsRows(sol: Solution): [string, string][] {
  const m = sol.metrics ?? {};
  const n = (k: string, unit: string, d = 3) => { const v = m[k]; return typeof v === 'number' ? `${fmt(v, d)} ${unit}` : '–'; };
  return [
    ['horizontal error RMS / 95 % / max', `${n('horizontal_rms_m', 'm')} / ${n('horizontal_p95_m', 'm')} / ${n('horizontal_max_m', 'm')}`],
    ['heading RMS', n('heading_rms_deg', 'deg')],
    ['velocity RMS', n('velocity_rms_m_s', 'm/s')],
    ['INS alone horizontal RMS', n('ins_horizontal_rms_m', 'm')],
    ['updates', String(m.n_updates ?? '–')],
    ['reference', String(m.reference ?? '–')],
    ['outages', Array.isArray(m.outages) ? (m.outages.length ? JSON.stringify(m.outages) : 'none') : '–'],
  ];
}

export async function solutionView(root: HTMLElement, id: string, signal: AbortSignal): Promise<void> {
  let sol: Solution;
  try { sol = await api.solution(id); } catch (e) { showError(root, e); return; }
  const rec = await api.recording(sol.recording_id).catch(() => null);
  root.append(h('h1', {}, sol.name || sol.id.slice(0, 8), ' ', statusBadge(sol.status)),
    h('p', { class: 'muted' }, 'recording ', rec ? h('a', { href: `#/recordings/${rec.id}` }, rec.name) : sol.recording_id,
      ` · created ${fmtDate(sol.created_at)} · code ${sol.code_version}`));
  if (sol.status !== 'succeeded') {
    const st = h('div', { id: 'sol-status' });
    root.append(st);
    if (sol.error) st.append(errorBox(sol.error.message, sol.error.details));
    if (sol.job && (sol.status === 'queued' || sol.status === 'running'))
      watchJob(sol.job.id, st, signal, () => { if (!signal.aborted) { clear(root); void solutionView(root, id, signal); } });
    return;
  }
  const t0 = rec?.start_t_gps_s ?? 0;
  const overview = await loadSolutionData(sol, t0, null);
  if (signal.aborted) return;

  root.append(section('Metrics', kvTable(metricsRows(sol)),
    h('p', {}, 'Download: ',
      h('a', { href: api.trajectoryCsvUrl(sol.id, 'fused') }, 'fused trajectory (CSV)'), ' · ',
      h('a', { href: api.trajectoryCsvUrl(sol.id, 'ins') }, 'INS trajectory (CSV)'), ' · ',
      h('a', { href: `api/v1/solutions/${sol.id}/series.parquet` }, 'full table (Parquet)')),
    h('details', {}, h('summary', {}, 'Configuration'), h('pre', {}, JSON.stringify(sol.config, null, 2)))));

  const theme = currentTheme;
  const trajHost = h('div', { class: 'sticky-traj' });
  const timeHost = h('div', { class: 'time-plots' });
  root.append(h('div', { class: 'solution-layout' }, section('Trajectory', trajHost), section('Time series', timeHost)));

  const traj = new PlotPanel(trajectorySpec(overview, theme()));
  trajHost.append(traj.el);
  await traj.render();
  const cursorIndex = () => traj.spec.data.length - 1;

  let current = overview;
  const onHover = (t: number | null) => {
    const p = t === null ? null : positionAt(current, t) ?? positionAt(overview, t);
    void Plotly.restyle(traj.gd, { x: [p ? [p.east_m] : []], y: [p ? [p.north_m] : []] }, [cursorIndex()]);
  };
  const builders: ((d: SolutionData) => PlotSpec | null)[] = [
    (d) => componentSpec(d, 'north', theme()),
    (d) => componentSpec(d, 'east', theme()),
    (d) => headingSpec(d, theme()),
    (d) => sigmaSpec(d, 'position', theme()),
    (d) => sigmaSpec(d, 'velocity', theme()),
    (d) => sigmaSpec(d, 'heading', theme()),
    (d) => errorSpec(d, theme(), r ? undefined : { rms: sol.metrics?.horizontal_rms_m ?? undefined, p95: sol.metrics?.horizontal_p95_m ?? undefined, max: sol.metrics?.horizontal_max_m ?? undefined }),
    (d) => headingErrorSpec(d, theme()),
    ...INNOV_COMPONENTS.map((c) => (d: SolutionData) => innovationSpec(d, c.key, theme())),
  ];
  let r: Range = null;
  const panels: { p: PlotPanel; build: (d: SolutionData) => PlotSpec | null }[] = [];
  let seq = 0;
  const link = new TimeLink(async (range) => {
    r = range;
    const my = ++seq;
    try {
      const d = range ? await loadSolutionData(sol, t0, range) : overview;
      if (my !== seq || signal.aborted) return;
      current = d;
      for (const { p, build } of panels) {
        const spec = build(d);
        if (spec) await p.render(link.applyRange(spec));
      }
    } catch { /* keep what is drawn */ }
  }, onHover);
  for (const build of builders) {
    const spec = build(overview);
    if (!spec) continue;
    const p = new PlotPanel(spec);
    timeHost.append(p.el);
    await p.render();
    link.add(p);
    panels.push({ p, build });
  }
  const reset = h('button', { type: 'button', class: 'secondary', onclick: () => void link.setRange(null) }, 'Reset time zoom');
  timeHost.prepend(h('div', { class: 'row' }, reset, h('span', { class: 'muted' }, 'Zoom or pan any time plot: the others follow and the window is re-fetched at full detail. Hover a time to see the position on the trajectory.')));
  onThemeChange(() => {
    if (signal.aborted) return;
    void traj.render(trajectorySpec(overview, theme()));
    for (const { p, build } of panels) { const s = build(current); if (s) void p.render(link.applyRange(s)); }
  });
}
