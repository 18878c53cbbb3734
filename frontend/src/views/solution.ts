/**
 * One solution: trajectory (Fig. 10/14), north(t)/east(t) (Fig. 12), heading, sigmas (Fig. 13),
 * innovations with +-3 sigma, error vs reference. Time plots share one axis; hovering a time marks
 * the position on the trajectory; zooming re-fetches the window at full detail.
 */
import { api, authState, credentialHeaders } from '../api/client';
import type { Json, Metrics, SeriesWindowRequest, Solution } from '../api/types';
import { alignmentText, coverageText, solutionWarnings } from '../lib/checks';
import { forwardVsSmoothed, metricAt, outageRows, readDiagnostics, restFloorsText, sigmaHonestyRows, withheldRows } from '../lib/diagnostics';
import { biasSpec, forwardMinusSmoothedSpec, nisSpec, whitenessSpec } from '../plots/diagnostics';
import {
  componentSpec, errorSpec, headingErrorSpec, headingSpec, INNOV_COMPONENTS, innovationSpec,
  positionAt, sigmaSpec, trajectorySpec, type SolutionData,
} from '../plots/solution';
import type { Columns, PlotSpec } from '../plots/types';
import { fmt, fmtCount, plotWidth, pointsFor } from '../plots/util';
import { clear, errorBox, fmtDate, h } from '../ui/dom';
import { LazyRunner } from '../lib/lazy';
import { afterPaint, loadPlotly, plotlyNow, yieldTask } from '../lib/plotly';
import { PlotPanel } from '../ui/plot';
import { TimeLink, type Range } from '../ui/linked';
import { currentTheme, onThemeChange } from '../ui/theme';
import { parseHash } from '../router';
import { checksBox, kvTable, section, showError, statusBadge } from './common';
import { sharingSection } from './sharing';
import { watchJob } from './jobwatch';

type Table = 'series' | 'gps' | 'innovations';
const TABLES: Table[] = ['series', 'gps', 'innovations'];

/** The columns a plot draws, per table: only these are requested, at the plot's pixel width. */
export type Need = Partial<Record<Table, string[]>>;

const FWD = (c: string) => [`forward_${c}`];

/** What each plot of the page draws (forward_* only exist for smoothed solutions). */
export const NEEDS: Record<string, Need> = {
  trajectory: {
    series: ['ins_east_m', 'ins_north_m', 'ref_east_m', 'ref_north_m', 'fused_east_m', 'fused_north_m', ...FWD('east_m'), ...FWD('north_m')],
    gps: ['east_m', 'north_m', 'ant1_east_m', 'ant1_north_m', 'ant2_east_m', 'ant2_north_m'],
  },
  north: { series: ['ins_north_m', 'fused_north_m', ...FWD('north_m')], gps: ['north_m'] },
  east: { series: ['ins_east_m', 'fused_east_m', ...FWD('east_m')], gps: ['east_m'] },
  heading: { series: ['ins_heading_deg', 'fused_heading_deg', ...FWD('heading_deg')], gps: ['heading_deg', 'ant2_east_m'] },
  sigma_position: { series: ['sd_north_m', 'sd_east_m', 'forward_sd_north_m', 'forward_sd_east_m'] },
  sigma_velocity: { series: ['sd_v_north_m_s', 'sd_v_east_m_s'] },
  sigma_heading: { series: ['sd_heading_deg'] },
  error: { series: ['err_horizontal_m', 'err_north_m', 'err_east_m'] },
  heading_error: { series: ['err_heading_deg'] },
  forward_minus_smoothed: { series: ['forward_minus_smoothed_m'] },
  bias_acc: { series: ['est_b_ax_m_s2', 'est_b_ay_m_s2'] },
  bias_gyro: { series: ['est_b_gz_deg_s'] },
  nis: { innovations: ['nis', 'dof'] },
  ...Object.fromEntries(INNOV_COMPONENTS.map((c) => [`innovation_${c.key}`, { innovations: [`innov_${c.key}`, `sd_innov_${c.key}`] }])),
};

/**
 * Fetches the columns of one plot at its pixel width (min/max per pixel column), keeping what
 * was fetched: the overview for good, the current zoom window until the next one. The windows
 * asked for in one task (every plot's overview, the drawn plots' windows after a zoom) go out
 * together as one series batch: one round trip and one access check for the whole page.
 */
export class SeriesLoader {
  private readonly overview = new Map<string, Promise<Columns | null>>();
  private window = new Map<string, Promise<Columns | null>>();
  private windowKey = '';
  private pending: { item: SeriesWindowRequest; resolve: (c: Columns | null) => void }[] = [];
  /** Windows per request (at most the API's 64): the batch is split evenly into requests of at most this many. */
  static perRequest = 8;

  constructor(private readonly solId: string, private readonly available: Record<Table, Set<string>>) {}

  static async open(solId: string): Promise<SeriesLoader> {
    const cols = await Promise.all(TABLES.map((t) => api.solutionColumns(solId, t).then((c) => new Set(c.columns)).catch(() => new Set<string>())));
    return new SeriesLoader(solId, { series: cols[0] as Set<string>, gps: cols[1] as Set<string>, innovations: cols[2] as Set<string> });
  }

  has(table: Table, col: string): boolean {
    return this.available[table].has(col);
  }

  table(table: Table, wanted: string[], r: Range, t0: number, widthPx: number): Promise<Columns | null> {
    const fields = wanted.filter((f) => this.available[table].has(f));
    if (fields.length === 0) return Promise.resolve(null);
    const max_points = pointsFor(widthPx, fields.length);
    const key = `${table}|${fields.join(',')}|${max_points}`;
    const wk = r ? `${r[0]},${r[1]}` : '';
    if (r && wk !== this.windowKey) { this.window = new Map(); this.windowKey = wk; }
    const cache = r ? this.window : this.overview;
    let p = cache.get(key);
    if (!p) {
      p = this.enqueue({ table, fields, max_points, ...(r ? { t0: r[0] + t0, t1: r[1] + t0 } : {}) });
      cache.set(key, p);
    }
    return p;
  }

  /** One window, sent with the others asked for in the same task (a failed batch: null each). */
  private enqueue(item: SeriesWindowRequest): Promise<Columns | null> {
    return new Promise((resolve) => {
      if (this.pending.length === 0) queueMicrotask(() => this.flush());
      this.pending.push({ item, resolve });
    });
  }

  /** Send the windows asked for so far now, as their own batch (the next ones go in another). */
  send(): void {
    if (this.pending.length) this.flush();
  }

  private flush(): void {
    const all = this.pending;
    this.pending = [];
    const n = Math.ceil(all.length / SeriesLoader.perRequest);
    const size = Math.ceil(all.length / n);
    for (let i = 0; i < all.length; i += size) {
      const part = all.slice(i, i + size);
      api.solutionSeriesBatch(this.solId, part.map((x) => x.item))
        .then((cols) => part.forEach((x, j) => x.resolve(cols[j] ?? null)))
        .catch(() => part.forEach((x) => x.resolve(null)));
    }
  }

  async data(sol: Solution, need: Need, r: Range, t0: number, widthPx: number): Promise<SolutionData> {
    const [series, gps, innovations] = await Promise.all(TABLES.map((t) => (need[t] ? this.table(t, need[t] as string[], r, t0, widthPx) : Promise.resolve(null))));
    return { series: series ?? { t_gps_s: [] }, gps: gps ?? null, innovations: innovations ?? null, t0_gps_s: t0, model: typeof sol.config.model === 'string' ? sol.config.model : undefined };
  }
}

export function metricsRows(sol: Solution): [string, string][] {
  const m = sol.metrics ?? {};
  const cov = coverageText(m.coverage as Json | undefined);
  const al = alignmentText(m as Json);
  const n = (k: string, unit: string, d = 3) => { const v = m[k]; return typeof v === 'number' ? `${fmt(v, d)} ${unit}` : '–'; };
  return [
    ['horizontal error RMS / 95 % / max, while driving', `${n('horizontal_rms_m', 'm')} / ${n('horizontal_p95_m', 'm')} / ${n('horizontal_max_m', 'm')}`],
    ...(cov ? [['scored', cov] as [string, string]] : []),
    ...(al ? [['alignment and convergence', al] as [string, string]] : []),
    ['heading error RMS, while driving', n('heading_rms_deg', 'deg')],
    ['velocity error RMS, while driving', n('velocity_rms_m_s', 'm/s')],
    ['INS alone horizontal RMS, while driving', n('ins_horizontal_rms_m', 'm')],
    ['GPS updates used', fmtCount(m.n_updates as number | undefined)],
    ['samples scored (while driving)', fmtCount(m.n_scored as number | undefined)],
    ['reference', String(m.reference ?? '–').replace(/_/g, ' ')],
    ['model', String(m.model ?? sol.config.model ?? 'paper_lkf')],
    ['estimate', String(m.estimate ?? 'forward')],
    ['outages', Array.isArray(m.outages) ? (m.outages.length ? `${m.outages.length} (table below)` : 'none') : '–'],
    ...withheldRows(m),
    ...alignmentRows(m),
  ];
}

function alignmentRows(m: Metrics): [string, string][] {
  const out: [string, string][] = [];
  const a = metricAt(m, 'alignment');
  if (a && typeof a === 'object' && !Array.isArray(a)) {
    const o = a as Record<string, Json>;
    out.push(['alignment', [typeof o.source === 'string' ? o.source : null,
      typeof o.heading_deg === 'number' ? `ψ₀ ${fmt(o.heading_deg, 2)} deg` : null,
      typeof o.sd_heading_deg === 'number' ? `σψ₀ ${fmt(o.sd_heading_deg, 3)} deg` : null].filter(Boolean).join(', ')]);
  }
  const pm = metricAt(m, 'pseudo_measurements');
  if (pm && typeof pm === 'object' && !Array.isArray(pm))
    out.push(['pseudo-measurements', Object.entries(pm).map(([k, v]) => `${k} ${String(v)}`).join(', ')]);
  const floors = restFloorsText(m);
  if (floors !== null) out.push(['raised to the rest-phase floors', floors]);
  const b = metricAt(m, 'bias_estimate_end');
  if (b && typeof b === 'object' && !Array.isArray(b)) {
    const o = b as Record<string, Json>;
    out.push(['bias estimate at the end', [['b_ax_m_s2', 'm/s²'], ['b_ay_m_s2', 'm/s²'], ['b_gz_deg_s', 'deg/s']]
      .filter(([k]) => typeof o[k as string] === 'number').map(([k, u]) => `${(k as string).split('_')[1]} ${fmt(o[k as string] as number, 5)} ${u}`).join(', ')]);
  }
  return out;
}

const pct = (v: number | null | undefined, d = 1) => (typeof v === 'number' && Number.isFinite(v) ? `${fmt(100 * v, d)} %` : '–');

/** NIS summary, sigma honesty and forward-vs-smoothed tables of the diagnostics panel. */
export function diagnosticsTables(sol: Solution): HTMLElement[] {
  const out: HTMLElement[] = [];
  const diag = readDiagnostics(sol.metrics);
  if (diag?.nis) {
    const n = diag.nis;
    out.push(h('table', { class: 'kv', id: 'nis-summary' }, h('caption', {}, 'Normalised innovation squared'),
      h('tbody', {},
        h('tr', {}, h('th', { scope: 'row' }, 'updates'), h('td', {}, String(n.n))),
        h('tr', {}, h('th', { scope: 'row' }, 'mean NIS / mean dof'), h('td', { 'data-value': n.mean_nis_over_dof ?? '' }, `${fmt(n.mean_nis_over_dof)} (1 expected)`)),
        h('tr', {}, h('th', { scope: 'row' }, 'outside χ² 95 %'), h('td', { 'data-value': n.fraction_outside_95 ?? '' }, `${pct(n.fraction_outside_95)} (${pct(n.expected_fraction_outside, 0)} expected)`)))));
  }
  if (diag?.sigma) {
    const rows = sigmaHonestyRows(diag.sigma);
    out.push(h('table', { class: 'data', id: 'sigma-honesty' },
      h('caption', {}, `Sigma honesty: position error inside k σ of the filter (${diag.sigma.n} samples, north and east)`),
      h('thead', {}, h('tr', {}, ['', 'observed', 'expected (Gaussian)', ''].map((c) => h('th', { scope: 'col' }, c)))),
      h('tbody', {}, rows.map((r) => h('tr', { 'data-k': r.k },
        h('th', { scope: 'row' }, `within ${r.k} σ`), h('td', { 'data-value': r.observed ?? '' }, pct(r.observed)), h('td', {}, pct(r.expected)),
        h('td', { class: r.verdict === 'ok' ? 'ok' : 'muted' }, r.verdict === 'optimistic' ? 'σ too small' : r.verdict === 'pessimistic' ? 'σ too large' : r.verdict ?? '')))),
      diag.sigma.nees_position_mean !== null ? h('tfoot', {}, h('tr', {}, h('th', { scope: 'row' }, 'mean NEES (2 expected)'), h('td', { colspan: 3 }, fmt(diag.sigma.nees_position_mean)))) : null));
  }
  const fs = forwardVsSmoothed(sol.metrics);
  if (fs.length)
    out.push(h('table', { class: 'data', id: 'forward-vs-smoothed' }, h('caption', {}, 'Forward filter vs smoothed (RTS), error vs reference'),
      h('thead', {}, h('tr', {}, ['', 'forward', 'smoothed'].map((c) => h('th', { scope: 'col' }, c)))),
      h('tbody', {}, fs.map((r) => h('tr', {}, h('th', { scope: 'row' }, `${r.label} (${r.unit})`), h('td', {}, fmt(r.forward)), h('td', {}, fmt(r.smoothed)))))));
  return out;
}

/** Outages (configured GPS masks and the aiding's own gaps) with their errors. */
export function outageTable(sol: Solution, t0: number): HTMLElement | null {
  const rows = outageRows(sol.metrics);
  if (!rows.length) return null;
  return h('table', { class: 'data', id: 'outage-table' },
    h('thead', {}, h('tr', {}, ['kind', 'start t − t₀ (s)', 'duration (s)', 'max error (m)', 'end error (m)', 'INS alone end error (m)'].map((c) => h('th', { scope: 'col' }, c)))),
    h('tbody', {}, rows.map((r) => h('tr', { 'data-kind': r.kind },
      h('td', {}, r.kind === 'gps_gap' ? 'GPS gap' : r.kind), h('td', {}, fmt(r.start_t_gps_s !== null ? r.start_t_gps_s - t0 : null, 1)),
      h('td', {}, fmt(r.duration_s, 1)), h('td', {}, fmt(r.max_error_m)), h('td', {}, fmt(r.end_error_m)), h('td', {}, fmt(r.ins_end_error_m))))));
}

export async function solutionView(root: HTMLElement, id: string, signal: AbortSignal, opts: { readOnly?: boolean; recordingHref?: (id: string) => string } = {}): Promise<void> {
  // the solution's table columns asked for with the solution itself (one round trip less
  // before the plots' data; a solution not solved yet gets no columns and does not use them)
  const loaderP = SeriesLoader.open(id);
  let sol: Solution;
  try { sol = await api.solution(id); } catch (e) { showError(root, e); return; }
  const rec = await api.recording(sol.recording_id).catch(() => null);
  const badge = statusBadge(sol.status);
  root.append(h('h1', {}, sol.name || sol.id.slice(0, 8), ' ', badge),
    h('p', { class: 'muted' }, 'recording ', rec ? h('a', { href: (opts.recordingHref ?? ((rid: string) => `#/recordings/${rid}`))(rec.id) }, rec.name) : sol.recording_id,
      ` · created ${fmtDate(sol.created_at)} · code ${sol.code_version}`));
  if (sol.status !== 'succeeded') {
    const st = h('div', { id: 'sol-status' });
    root.append(st);
    if (sol.error) st.append(errorBox(sol.error.message, sol.error.details));
    if (sol.job && (sol.status === 'queued' || sol.status === 'running'))
      watchJob(sol.job.id, st, signal, () => { if (!signal.aborted) { clear(root); void solutionView(root, id, signal, opts); } }, { el: badge, statusOf: (s) => s });
    return;
  }
  const t0 = rec?.start_t_gps_s ?? 0;
  // a plain link carries the session cookie; a share link needs its header -> fetch + blob
  const dl = (url: string, text: string, file: string) => h('a', {
    href: url,
    onclick: authState.shareToken ? (e: Event) => { e.preventDefault(); void downloadWithHeaders(url, file); } : undefined,
  }, text);
  const loader = await loaderP;
  if (signal.aborted) return;

  const checks = checksBox(solutionWarnings(sol.metrics as Json | undefined));
  if (checks) root.append(checks);
  root.append(section('Metrics', kvTable(metricsRows(sol)),
    h('p', { id: 'downloads' }, 'Download: ',
      dl(api.solutionReportUrl(sol.id), 'report (HTML, opens offline)', `${sol.id}_report.html`), ' · ',
      dl(api.trajectoryCsvUrl(sol.id, 'fused'), 'fused trajectory (CSV)', `${sol.id}_fused.csv`), ' · ',
      dl(api.trajectoryCsvUrl(sol.id, 'ins'), 'INS trajectory (CSV)', `${sol.id}_ins.csv`), ' · ',
      dl(api.trajectoryExportUrl(sol.id, 'geojson'), 'GeoJSON', `${sol.id}_fused.geojson`), ' · ',
      dl(api.trajectoryExportUrl(sol.id, 'kml'), 'KML (Google Earth)', `${sol.id}_fused.kml`), ' · ',
      dl(`api/v1/solutions/${sol.id}/series.parquet`, 'full table (Parquet)', `${sol.id}.parquet`)),
    h('details', {}, h('summary', {}, 'Configuration'), h('pre', {}, JSON.stringify(sol.config, null, 2)))));

  const diagTables = diagnosticsTables(sol);
  const diag = readDiagnostics(sol.metrics);
  const wSpec = diag ? whitenessSpec(diag.whiteness, currentTheme()) : null;
  const diagPlots = h('div', { class: 'diag-plots' });
  const whitePanel = wSpec ? new PlotPanel(wSpec) : null;
  const diagHost = h('div', { class: 'diag-grid' }, h('div', {}, diagTables), h('div', {}, whitePanel?.el ?? null));
  if (diagTables.length || whitePanel || loader.has('innovations', 'nis'))
    root.append(h('section', { class: 'card', id: 'diagnostics', 'aria-labelledby': 'sec-diagnostics' },
      h('h2', { id: 'sec-diagnostics' }, 'Filter diagnostics'), diagHost, diagPlots));
  const outTable = outageTable(sol, t0);
  if (outTable) root.append(section('Outages', outTable));

  const theme = currentTheme;
  const trajHost = h('div', { class: 'sticky-traj' });
  const timeHost = h('div', { class: 'time-plots' });
  root.append(h('div', { class: 'solution-layout' }, section('Trajectory', trajHost), section('Time series', timeHost)));
  if (!opts.readOnly) {
    const shareHost = h('div', { id: 'sharing' });
    root.append(shareHost);
    void sharingSection('solutions', sol.id).then((el) => { if (el && !signal.aborted) shareHost.append(el); });
  }

  const defs: [string, (d: SolutionData) => PlotSpec | null, HTMLElement][] = [
    ['north', (d) => componentSpec(d, 'north', theme()), timeHost],
    ['east', (d) => componentSpec(d, 'east', theme()), timeHost],
    ['heading', (d) => headingSpec(d, theme()), timeHost],
    ['sigma_position', (d) => sigmaSpec(d, 'position', theme()), timeHost],
    ['sigma_velocity', (d) => sigmaSpec(d, 'velocity', theme()), timeHost],
    ['sigma_heading', (d) => sigmaSpec(d, 'heading', theme()), timeHost],
    ['error', (d) => errorSpec(d, theme(), r ? undefined : { rms: sol.metrics?.horizontal_rms_m ?? undefined, p95: sol.metrics?.horizontal_p95_m ?? undefined, max: sol.metrics?.horizontal_max_m ?? undefined }), timeHost],
    ['heading_error', (d) => headingErrorSpec(d, theme(), r ? undefined : { rms: sol.metrics?.heading_rms_deg ?? undefined }), timeHost],
    ['forward_minus_smoothed', (d) => forwardMinusSmoothedSpec(d, theme()), timeHost],
    ['bias_acc', (d) => biasSpec(d, 'acc', theme()), timeHost],
    ['bias_gyro', (d) => biasSpec(d, 'gyro', theme()), timeHost],
    ...INNOV_COMPONENTS.map((c) => [`innovation_${c.key}`, (d: SolutionData) => innovationSpec(d, c.key, theme()), timeHost] as [string, (d: SolutionData) => PlotSpec | null, HTMLElement]),
    // a time plot hosted in the diagnostics panel (linked to the time axis like the others)
    ['nis', (d) => nisSpec(d, theme()), diagPlots],
  ];
  // the overviews of every plot asked for at once (the trajectory's and the time plots')
  const trajP = loader.data(sol, NEEDS.trajectory as Need, null, t0, plotWidth(trajHost));
  const overviewsP = Promise.all(defs.map(([name, , host]) => loader.data(sol, NEEDS[name] ?? {}, null, t0, plotWidth(host))));
  // the page's own content is painted before plotly is evaluated (about half a second on a slow
  // machine); plotly's files are asked for after the overviews, which the view waits for
  await afterPaint();
  if (signal.aborted) return;
  void loadPlotly();
  const lazy = new LazyRunner();
  signal.addEventListener('abort', () => lazy.close());

  const trajData = await trajP;
  if (signal.aborted) return;
  const traj = new PlotPanel(trajectorySpec(trajData, theme()));
  traj.gd.style.minHeight = `${(traj.spec.layout.height as number | undefined) ?? 450}px`;
  trajHost.append(traj.el);
  let trajDrawn: Promise<void> | null = null;
  const drawTraj = () => (trajDrawn ??= lazy.run(() => traj.render(trajectorySpec(trajData, theme()))));
  const cursorIndex = () => traj.spec.data.length - 1;

  const onHover = (t: number | null) => {
    const Plotly = plotlyNow();
    if (!Plotly || !(traj.gd as unknown as { _fullLayout?: unknown })._fullLayout) return;
    const p = t === null ? null : positionAt(trajData, t);
    void Plotly.restyle(traj.gd, { x: [p ? [p.east_m] : []], y: [p ? [p.north_m] : []] }, [cursorIndex()]);
  };
  /** A time plot: drawn when it comes near the viewport, its detail fetched for the range it shows. */
  interface Item {
    name: string; build: (d: SolutionData) => PlotSpec | null; need: Need; data: SolutionData; p: PlotPanel;
    drawn: boolean; queued: Promise<void> | null; shows: string; busy: Promise<void>;
  }
  const rangeKey = (x: Range) => (x ? `${x[0]},${x[1]}` : '');
  const items: Item[] = [];
  let seq = 0;
  /** One item's work after its earlier work (no two renders of one plot at once). */
  const serial = (it: Item, job: () => Promise<void>) => (it.busy = it.busy.then(job).catch(() => undefined));
  const detail = (it: Item, d: SolutionData, want: Range) => serial(it, async () => {
    if (want !== r || signal.aborted) return;
    it.data = d;
    it.shows = rangeKey(want);
    const spec = it.build(d);
    link.settled(it.p);
    if (spec) await it.p.render(link.applyRange(spec));
  });
  const refresh = async (it: Item) => {
    const want = r;
    const d = await loader.data(sol, it.need, want, t0, plotWidth(it.p.gd));
    await detail(it, d, want);
  };
  const draw = (it: Item) => (it.queued ??= lazy.run(async () => {
    if (signal.aborted) return;
    await serial(it, async () => {
      const spec = it.build(it.data);
      if (!spec) return;
      await it.p.render(link.applyRange(spec));
      it.drawn = true;
      link.add(it.p);
    });
    if (it.drawn && it.shows !== rangeKey(r)) await refresh(it);
  }));
  let r: Range = null;
  const link = new TimeLink(async (range) => {
    r = range;
    const my = ++seq;
    // the drawn plots on screen first: their windows asked for together (one batch), then drawn
    // one per task; the drawn plots off screen: their windows in the batches sent right after,
    // drawn one per task once those on screen are; plots not drawn yet get theirs when drawn
    const drawn = items.filter((it) => it.drawn);
    const vis = drawn.filter((it) => lazy.onScreen(it.p.el));
    const off = drawn.filter((it) => !vis.includes(it));
    const fetchAll = (its: Item[]) => its.map((it) => loader.data(sol, it.need, range, t0, plotWidth(it.p.gd)).catch(() => null));
    const drawAll = async (its: Item[], ds: Promise<SolutionData | null>[]) => {
      for (const [i, it] of its.entries()) {
        const d = await ds[i];
        if (my !== seq || signal.aborted) return false;
        if (d && it.shows !== rangeKey(range)) await detail(it, d, range);
        await yieldTask();
      }
      return true;
    };
    const visData = fetchAll(vis);
    loader.send(); // the plots on screen in a batch of their own, sent first
    const rest = off.filter((it) => it.shows !== rangeKey(range));
    const restData = fetchAll(rest);
    if (!(await drawAll(vis, visData))) return;
    await drawAll(rest, restData);
  }, onHover);
  // overview of every plot fetched together; every plot drawn once (when near), on the common range
  const datas = await overviewsP;
  if (signal.aborted) return;
  const built = defs.map(([name, build, host], i) => {
    const data = datas[i] as SolutionData;
    return { name, build, host, data, spec: build(data) };
  });
  const query = parseHash(location.hash).query;
  link.preset(built.flatMap((b) => (b.spec ? [b.spec] : [])), query);
  for (const { name, build, host, data, spec } of built) {
    if (!spec) continue;
    const p = new PlotPanel(spec);
    p.gd.style.minHeight = `${(spec.layout.height as number | undefined) ?? 450}px`; // a placeholder of the plot's size
    host.append(p.el);
    items.push({ name, build, need: NEEDS[name] ?? {}, data, p, drawn: false, queued: null, shows: '', busy: Promise.resolve() });
  }
  // the plots on screen now (the view is ready when they are drawn), the rest when scrolled near
  // (those within the observer's margin right after, one per task)
  const first: Promise<void>[] = [];
  if (lazy.onScreen(traj.el)) first.push(drawTraj());
  lazy.watch(traj.el, () => void drawTraj());
  for (const it of items) {
    if (lazy.onScreen(it.p.el)) first.push(draw(it));
    lazy.watch(it.p.el, () => {
      if (!it.drawn) void draw(it);
      else if (it.shows !== rangeKey(r)) void lazy.run(() => refresh(it));
    });
  }
  let whiteDrawn: Promise<void> | null = null;
  if (whitePanel) lazy.watch(whitePanel.el, () => void (whiteDrawn ??= lazy.run(() => whitePanel.render())));
  await Promise.all(first);
  if (signal.aborted) return;
  await link.start(query);
  const reset = h('button', { type: 'button', class: 'secondary', onclick: () => void link.setRange(null) }, 'Reset time zoom');
  timeHost.prepend(h('div', { class: 'row' }, reset, h('span', { class: 'muted' }, 'Zoom (drag, or the mouse wheel) or pan any time plot: the others follow and the window is re-fetched at full detail. Hover a time to see the position on the trajectory.')));
  onThemeChange(() => {
    if (signal.aborted) return;
    if (trajDrawn) void traj.render(trajectorySpec(trajData, theme()));
    if (whiteDrawn && whitePanel && diag) { const ws = whitenessSpec(diag.whiteness, theme()); if (ws) void whitePanel.render(ws); }
    for (const it of items) if (it.drawn) void serial(it, async () => { const s = it.build(it.data); if (s) await it.p.render(link.applyRange(s)); });
  });
}

async function downloadWithHeaders(url: string, filename: string): Promise<void> {
  const r = await fetch(url, { headers: credentialHeaders('GET') });
  if (!r.ok) return;
  const blobUrl = URL.createObjectURL(await r.blob());
  const a = h('a', { href: blobUrl, download: filename });
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(blobUrl), 1000);
}
