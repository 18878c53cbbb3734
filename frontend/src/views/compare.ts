/**
 * Compare two or more solutions: trajectories, errors and sigmas overlaid (one stable colour per
 * solution), metrics side by side with deltas to the baseline, configuration differences
 * (differences only by default), plots relative to the baseline.
 */
import { api } from '../api/client';
import type { Recording, Solution } from '../api/types';
import { configDiff, formatValue } from '../lib/diff';
import { deltaClass, metricsMatrix, solutionsAsSweep } from '../lib/metrics_table';
import { parcoordsSpec } from '../plots/sweep';
import { assignColors } from '../plots/colors';
import { compareColumnSpec, compareTrajectorySpec, distanceToBaselineSpec, type CompareEntry } from '../plots/compare';
import type { PlotSpec } from '../plots/types';
import { fmt, fmtCount, fmtDelta, plotWidth, pointsFor } from '../plots/util';
import { href, idsParam } from '../router';
import { h, nextTask } from '../ui/dom';
import { PlotPanel } from '../ui/plot';
import { TimeLink, type Range } from '../ui/linked';
import { currentTheme } from '../ui/theme';
import { section, showError } from './common';

const EVERY = 'every IMU sample, standstill included (the metrics table scores driving only)';
const COLUMNS: { key: string; title: string; unit: string; name: string; angular?: boolean; covers: string }[] = [
  { key: 'err_horizontal_m', title: 'horizontal error vs reference', unit: 'm', name: 'compare_error', covers: EVERY },
  { key: 'err_heading_deg', title: 'heading error vs reference', unit: 'deg', name: 'compare_heading_error', angular: true, covers: EVERY },
  { key: 'fused_heading_deg', title: 'heading estimate', unit: 'deg', name: 'compare_heading', angular: true, covers: "every IMU sample, each solution's estimate" },
  { key: 'sd_north_m', title: 'σ north', unit: 'm', name: 'compare_sd_north', covers: "the filter's own σ, every IMU sample" },
  { key: 'sd_east_m', title: 'σ east', unit: 'm', name: 'compare_sd_east', covers: "the filter's own σ, every IMU sample" },
  { key: 'sd_v_north_m_s', title: 'σ v north', unit: 'm/s', name: 'compare_sd_v_north', covers: "the filter's own σ, every IMU sample" },
  { key: 'sd_heading_deg', title: 'σ heading', unit: 'deg', name: 'compare_sd_heading', covers: "the filter's own σ, every IMU sample" },
];


export async function compareView(root: HTMLElement, query: URLSearchParams, signal: AbortSignal): Promise<void> {
  const ids = idsParam(query);
  const baselineId = query.get('baseline') && ids.includes(query.get('baseline') ?? '') ? (query.get('baseline') as string) : (ids[0] ?? null);
  const relative = query.get('rel') === '1';
  const showAll = query.get('all') === '1';
  const go = (patch: Record<string, string | string[] | undefined>) => {
    location.hash = href('/compare', { ids, baseline: baselineId ?? undefined, rel: relative ? '1' : undefined, all: showAll ? '1' : undefined, t: query.get('t') ?? undefined, ...patch });
  };
  root.append(h('h1', {}, 'Compare solutions'));
  if (ids.length < 2) { root.append(h('p', {}, 'Choose two or more solutions on a recording page (URL: #/compare?ids=a,b&baseline=a).')); return; }
  let sols: Solution[];
  try { sols = await Promise.all(ids.map((i) => api.solution(i))); } catch (e) { showError(root, e); return; }
  const recs = new Map<string, Recording>();
  for (const rid of new Set(sols.map((s) => s.recording_id))) {
    const r = await api.recording(rid).catch(() => null);
    if (r) recs.set(rid, r);
  }
  // one GPS time axis for all: t0 = the earliest recording start (solutions of different
  // recordings are placed at their own GPS times, not each on its own start)
  const starts = [...recs.values()].map((r) => r.start_t_gps_s).filter((v): v is number => typeof v === 'number');
  const t0 = starts.length ? Math.min(...starts) : 0;
  const crossRecording = new Set(sols.map((s) => s.recording_id)).size > 1;
  const baseRec = sols.find((s) => s.id === baselineId)?.recording_id;
  const comparable = (s: Solution) => !crossRecording || s.recording_id === baseRec;
  const colors = assignColors(ids);
  const label = (s: Solution) => s.name || s.id.slice(0, 8);
  const recName = (s: Solution) => recs.get(s.recording_id)?.name ?? s.recording_id.slice(0, 8);

  // controls
  const baseSel = h('select', { id: 'baseline-select' }, sols.map((s) => h('option', { value: s.id, selected: s.id === baselineId }, label(s))));
  baseSel.addEventListener('change', () => go({ baseline: baseSel.value }));
  const relCb = h('input', { type: 'checkbox', id: 'relative-toggle', checked: relative });
  relCb.addEventListener('change', () => go({ rel: relCb.checked ? '1' : undefined }));
  root.append(h('div', { class: 'toolbar' },
    h('label', { for: 'baseline-select' }, 'Baseline'), baseSel,
    h('label', { class: 'check', for: 'relative-toggle' }, relCb, ' plots relative to the baseline'),
    h('span', { class: 'legend' }, sols.map((s) => h('span', { class: 'swatch-item' }, h('span', { class: 'swatch', style: `background:${colors.get(s.id)}` }), label(s), s.id === baselineId ? ' (baseline)' : '')))),
    h('p', {}, h('a', { href: api.comparisonReportUrl(ids, baselineId), id: 'compare-report', download: 'comparison_report.html' }, 'Download the comparison report (HTML, opens offline)')));
  if (crossRecording)
    root.append(h('div', { class: 'note', id: 'cross-recording-note', role: 'note' },
      h('strong', {}, 'Solutions of different recordings. '),
      `Plots share one GPS time axis (t₀ = the earliest start, GPS week ${Math.floor(t0 / 604800)} ${fmt(t0 - 604800 * Math.floor(t0 / 604800), 1)} s); `,
      'differences are shown only where the recordings overlap in time; metric deltas across recordings are not comparable (different drives, references and durations) and are not coloured. Recordings: ',
      [...recs.values()].map((r) => r.name).join(', '), '.'));

  // metrics table
  const mm = metricsMatrix(sols, baselineId);
  const baseIdx = sols.findIndex((s) => s.id === baselineId);
  root.append(section('Metrics', h('div', { class: 'table-scroll' }, h('table', { class: 'data', id: 'metrics-table' },
    h('thead', {}, h('tr', {}, h('th', { scope: 'col' }, 'metric'), sols.map((s) => h('th', { scope: 'col', style: `border-bottom: 3px solid ${colors.get(s.id)}` }, h('a', { href: `#/solutions/${s.id}` }, label(s)))))),
    h('tbody', {},
      crossRecording ? h('tr', { 'data-key': 'recording' }, h('th', { scope: 'row' }, 'recording'), sols.map((s) => h('td', {}, recName(s)))) : null,
      h('tr', { 'data-key': 'model' }, h('th', { scope: 'row' }, 'model / estimate'),
        sols.map((s) => h('td', {}, `${String(s.config.model ?? 'paper_lkf')} / ${String(s.metrics?.estimate ?? (s.config.smoother === true ? 'smoothed' : 'forward'))}`))),
      mm.map((row) => h('tr', { 'data-key': row.key }, h('th', { scope: 'row' }, `${row.label}${row.unit ? ` (${row.unit})` : ''}`),
        row.cells.map((c, i) => {
          const s = sols[i] as Solution;
          const b = baseIdx >= 0 ? (row.cells[baseIdx]?.value ?? null) : null;
          const verdict = deltaClass(row, c.value, b);
          const delta = s.id === baselineId || c.delta === null ? null
            : !comparable(s) ? h('span', { class: 'delta not-comparable', title: 'another recording: not comparable with the baseline' }, ' (other recording)')
            : h('span', { class: `delta${verdict ? ' ' + verdict : ''}`, 'data-verdict': verdict || 'neutral' }, ` (${fmtDelta(c.delta, 3, row.count)})`);
          return h('td', { 'data-value': c.value ?? '' }, row.count ? fmtCount(c.value) : fmt(c.value), delta);
        })))))),
    h('p', { class: 'muted' }, 'Green: better than the baseline, red: worse. Errors: lower is better; NIS/dof and the σ coverage: closer to their expected value (1, 68.3 %, 95.4 %, 5 %) is better. Errors are scored while driving, against the reference named on each solution page.')));

  // configuration differences (absent keys count as their defaults)
  const defaults = await api.configDefaults().then((d) => d.config as unknown).catch(() => undefined);
  const rows = configDiff(sols.map((s) => s.config), defaults);
  const shown = showAll ? rows : rows.filter((r) => r.differs);
  const allCb = h('input', { type: 'checkbox', id: 'config-all', checked: showAll });
  allCb.addEventListener('change', () => go({ all: allCb.checked ? '1' : undefined }));
  root.append(section('Configuration', h('label', { class: 'check', for: 'config-all' }, allCb, ' show all keys (default: differences only)'),
    shown.length === 0 ? h('p', {}, 'The configurations are identical.') :
      h('div', { class: 'table-scroll' }, h('table', { class: 'data', id: 'config-table' },
        h('thead', {}, h('tr', {}, h('th', { scope: 'col' }, 'key'), sols.map((s) => h('th', { scope: 'col' }, label(s))))),
        h('tbody', {}, shown.map((r) => h('tr', { class: r.differs ? 'differs' : '', 'data-key': r.key }, h('th', { scope: 'row' }, r.key), r.values.map((v) => h('td', {}, formatValue(v))))))))));

  // parallel coordinates of any chosen solutions: the differing settings and the metrics
  const pc = sols.length >= 2 ? parcoordsSpec(solutionsAsSweep(sols, rows), currentTheme()) : null;
  if (pc) {
    pc.name = 'compare_parcoords';
    pc.layout.title = { text: `${sols.length} solutions: the settings that differ and the metrics`, font: { size: 14 } };
    const pcPanel = new PlotPanel(pc);
    root.append(section('Parallel coordinates', pcPanel.el));
    await pcPanel.render();
  }

  // plots: each requests only its columns, at its pixel width
  const range = (r: Range) => (r ? { t0: r[0] + t0, t1: r[1] + t0 } : {});
  const load = async (fields: string[], r: Range, width: number, withGps = false): Promise<CompareEntry[]> => Promise.all(sols.map(async (s, i) => ({
    id: s.id, label: label(s), color: colors.get(s.id) ?? '#000',
    series: await api.solutionSeries(s.id, 'series', { max_points: pointsFor(width, fields.length), fields, ...range(r) }).catch(() => ({ t_gps_s: [] })),
    gps: withGps && i === 0 && !crossRecording ? await api.solutionSeries(s.id, 'gps', { max_points: pointsFor(width, 2), fields: ['north_m', 'east_m'] }).catch(() => null) : null,
  })));
  const theme = currentTheme;
  const trajHost = h('div', {});
  const timeHost = h('div', { class: 'time-plots' });
  root.append(section('Trajectories', trajHost), section(relative ? `Relative to ${baselineId ? label(sols.find((s) => s.id === baselineId) as Solution) : ''}` : 'Errors and sigmas', timeHost));
  const base = relative ? baselineId : null;
  const defs: { fields: string[]; build: (e: CompareEntry[]) => PlotSpec | null }[] = [
    ...(base ? [{ fields: ['fused_north_m', 'fused_east_m'], build: (e: CompareEntry[]) => distanceToBaselineSpec(e, base, t0, theme()) }] : []),
    ...COLUMNS.map((c) => ({ fields: [c.key], build: (e: CompareEntry[]) => compareColumnSpec(e, c.key, { ...c, t0_gps_s: t0, baselineId: base, timeTitle: crossRecording ? 'GPS time − t₀ of the earliest recording (s)' : undefined }, theme()) })),
  ];
  let trajEntries: CompareEntry[];
  let overviews: CompareEntry[][];
  try {
    [trajEntries, ...overviews] = await Promise.all([
      load(['fused_north_m', 'fused_east_m'], null, plotWidth(trajHost), true),
      ...defs.map((d) => load(d.fields, null, plotWidth(timeHost))),
    ]);
  } catch (e) { showError(root, e); return; }
  if (signal.aborted) return;
  const traj = new PlotPanel(compareTrajectorySpec(trajEntries, theme()));
  trajHost.append(traj.el);
  await traj.render();
  const panels: { p: PlotPanel; fields: string[]; build: (e: CompareEntry[]) => PlotSpec | null }[] = [];
  let seq = 0;
  const link = new TimeLink(async (r) => {
    const my = ++seq;
    await Promise.all(panels.map(async ({ p, fields, build }) => {
      try {
        const e = await load(fields, r, plotWidth(p.gd));
        if (my !== seq || signal.aborted) return;
        const s = build(e);
        if (s) await p.render(link.applyRange(s));
      } catch { /* keep */ }
    }));
  });
  for (const [i, d] of defs.entries()) {
    const spec = d.build(overviews[i] as CompareEntry[]);
    if (!spec) continue;
    const p = new PlotPanel(spec);
    timeHost.append(p.el);
    await nextTask();
    await p.render();
    link.add(p);
    panels.push({ p, fields: d.fields, build: d.build });
  }
  await link.start(query);
}
