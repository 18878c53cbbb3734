/**
 * One recording: processing status, sync (time reference, PPS, marker, clock fit, leap seconds),
 * calibration (turn-on biases, temperature), GPS quality (fix state, outages, Fig. 9 baseline
 * error), raw IMU channels, its solutions with metrics, and the configure form.
 */
import { api } from '../api/client';
import type { Json, JsonObject, Recording, Solution } from '../api/types';
import { channelsSpec, clockResidualSpec, baselineErrorSpec, gpsQualitySpec, timeReferenceSpec, type SyncInfo } from '../plots/recording';
import type { Columns, PlotSpec } from '../plots/types';
import { fmt, plotWidth, pointsFor } from '../plots/util';
import { href, parseHash } from '../router';
import { clear, errorBox, fmtDate, fmtDuration, h } from '../ui/dom';
import { PlotPanel } from '../ui/plot';
import { TimeLink, type Range } from '../ui/linked';
import { currentTheme, onThemeChange } from '../ui/theme';
import { checksBox, kvTable, section, showError, statusBadge } from './common';
import { recordingWarnings } from '../lib/checks';
import { sharingSection } from './sharing';
import { calibrationRows, gpsQualityRows, imuLogSyncRows, isImuLogReport, reportNotes } from '../lib/report';
import { configureForm } from './configure';
import { recordingStatusOfJob, watchJob } from './jobwatch';
import { sweepForm, sweepList } from './sweep';

const MAX_POINTS = 3000;

function obj(j: Json | undefined): JsonObject {
  return j && typeof j === 'object' && !Array.isArray(j) ? j : {};
}

/** Options of a recording page opened through a share link: nothing that writes, links stay in the link. */
export interface ViewOptions {
  readOnly?: boolean;
  solutionHref?: (id: string) => string;
}

export function solutionsTable(sols: Solution[], onChange: () => void, opts: ViewOptions = {}): HTMLElement {
  const solHref = opts.solutionHref ?? ((sid: string) => `#/solutions/${sid}`);
  const selected = new Set<string>();
  const compare = h('a', { class: 'button disabled', id: 'compare-selected', 'aria-disabled': 'true', href: '#' }, 'Compare selected');
  const upd = () => {
    const ids = [...selected];
    const ok = ids.length >= 2;
    compare.classList.toggle('disabled', !ok);
    compare.setAttribute('aria-disabled', String(!ok));
    compare.setAttribute('href', ok ? href('/compare', { ids, baseline: ids[0] }) : '#');
  };
  compare.addEventListener('click', (e) => { if (selected.size < 2) e.preventDefault(); });
  const m = (s: Solution, k: string) => { const v = s.metrics?.[k]; return typeof v === 'number' ? fmt(v) : '–'; };
  return h('div', {},
    h('table', { class: 'data', id: 'solutions-table' },
      h('thead', {}, h('tr', {}, ['', 'Name', 'Status', 'RMS (m)', '95 % (m)', 'max (m)', 'ψ RMS (deg)', 'INS RMS (m)', 'updates', 'reference', 'created', ''].map((c) => h('th', { scope: 'col' }, c)))),
      h('tbody', {}, sols.map((s) => {
        const cb = h('input', { type: 'checkbox', 'aria-label': `select ${s.name} for comparison`, disabled: s.status !== 'succeeded' });
        cb.addEventListener('change', () => { if (cb.checked) selected.add(s.id); else selected.delete(s.id); upd(); });
        return h('tr', { 'data-id': s.id, 'data-status': s.status },
          h('td', {}, cb),
          h('td', {}, h('a', { href: solHref(s.id) }, s.name || s.id.slice(0, 8))),
          h('td', {}, statusBadge(s.status), s.job && !['succeeded', 'failed', 'cancelled'].includes(s.status) ? ` ${Math.round((s.job.progress ?? 0) * 100)} %` : '', s.error ? h('div', { class: 'error-line' }, s.error.message) : null),
          h('td', {}, m(s, 'horizontal_rms_m')), h('td', {}, m(s, 'horizontal_p95_m')), h('td', {}, m(s, 'horizontal_max_m')),
          h('td', {}, m(s, 'heading_rms_deg')), h('td', {}, m(s, 'ins_horizontal_rms_m')), h('td', {}, String(s.metrics?.n_updates ?? '–')),
          h('td', {}, String(s.metrics?.reference ?? '–')), h('td', {}, fmtDate(s.created_at)),
          h('td', {}, opts.readOnly ? null : h('button', { type: 'button', class: 'danger small', 'aria-label': `delete solution ${s.name}`, onclick: async () => { await api.deleteSolution(s.id); onChange(); } }, 'Delete')));
      }))),
    opts.readOnly ? null : h('div', { class: 'row' }, compare));
}

export async function recordingView(root: HTMLElement, id: string, signal: AbortSignal, opts: ViewOptions = {}, preloaded?: Recording): Promise<void> {
  let rec: Recording;
  try { rec = preloaded ?? await api.recording(id); } catch (e) { showError(root, e); return; }
  const head = h('div', {});
  const status = h('div', { id: 'rec-status' });
  root.append(head, status);
  const badge = statusBadge(rec.status);
  head.append(h('h1', {}, rec.name, ' ', badge),
    h('p', { class: 'muted' }, `created ${fmtDate(rec.created_at)} · duration ${fmtDuration(rec.duration_s)} · tags: ${rec.tags.join(', ') || '–'} · files: `,
      ...(opts.readOnly ? [h('span', {}, rec.files.map((f) => f.name).join(', '))] : rec.files.map((f) => h('a', { class: 'tag', href: `api/v1/recordings/${rec.id}/files/${encodeURIComponent(f.name)}` }, `${f.name} (${f.role})`)))));
  if (rec.status === 'pending' || rec.status === 'processing') {
    if (rec.job) watchJob(rec.job.id, status, signal, () => { if (!signal.aborted) { clear(root); void recordingView(root, id, signal, opts); } }, { el: badge, statusOf: recordingStatusOfJob });
    else status.append(h('p', {}, 'Waiting for processing…'));
    return;
  }
  if (rec.status === 'failed') {
    status.append(h('h2', {}, 'Processing failed'), errorBox(rec.error?.message ?? 'unknown error', rec.error?.details ?? []));
    if (rec.job && !opts.readOnly) status.append(h('button', { type: 'button', onclick: async () => { await api.retryJob(rec.job!.id); clear(root); void recordingView(root, id, signal); } }, 'Retry processing'));
    return;
  }
  const report = obj(rec.report);
  const sync = obj(report.sync);
  const cal = obj(report.calibration);
  const gps = obj(report.gps);
  const t0 = rec.start_t_gps_s ?? (obj(report.recording).start_t_gps_s as number) ?? 0;
  const theme = currentTheme;

  // --- solutions + configure
  const solHost = h('div', { id: 'solutions' }, 'Loading…');
  const loadSolutions = async () => {
    try {
      const page = await api.solutions({ recording_id: id, limit: 200 });
      clear(solHost);
      solHost.append(page.items.length ? solutionsTable(page.items, () => void loadSolutions(), opts) : h('p', {}, opts.readOnly ? 'No solutions.' : 'No solutions yet: configure one below.'));
      if (page.items.some((s) => s.status === 'queued' || s.status === 'running') && !signal.aborted)
        setTimeout(() => { if (!signal.aborted) void loadSolutions(); }, 1000);
    } catch (e) { clear(solHost); showError(solHost, e); }
  };
  const cfgHost = h('div', {});
  const sweepHost = h('div', { id: 'sweeps' });
  root.append(section('Solutions', solHost));
  // the recording's own data first; its actions (configure, sweeps, sharing) after it
  const actions = h('div', { id: 'recording-actions' });
  if (!opts.readOnly) actions.append(section('Configure new solutions', cfgHost), section('Sweeps and autotuning', sweepHost));
  root.append(actions);
  const put = (el: HTMLElement) => { root.insertBefore(el, actions); };
  void loadSolutions();
  if (!opts.readOnly) {
    const shareHost = h('div', { id: 'sharing' });
    actions.append(shareHost);
    void sharingSection('recordings', id).then((el) => { if (el && !signal.aborted) shareHost.append(el); });
  }
  if (!opts.readOnly) {
    api.configDefaults().then((d) => {
      const kinds = (obj(report.recording).gps_solutions as string[] | undefined) ?? Object.keys(gps);
      cfgHost.append(configureForm(id, d, kinds, () => void loadSolutions()));
      sweepHost.append(sweepForm(id, d));
    }).catch((e) => showError(cfgHost, e));
    void sweepList(id).then((el) => sweepHost.prepend(el)).catch((e) => showError(sweepHost, e));
  }

  // --- report sections with linked time plots
  const panels: { panel: PlotSpecPanel; series: string; fields?: string[] }[] = [];
  type PlotSpecPanel = { p: PlotPanel; build: (c: Columns) => PlotSpec | null };
  const link = new TimeLink((r) => void refetch(r));
  const cache = new Map<string, Columns>();
  const columnsOf = new Map<string, Promise<string[]>>();
  const seriesColumns = (name: string) => {
    let p = columnsOf.get(name);
    if (!p) { p = api.recordingSeriesColumns(id, name).then((c) => c.columns); columnsOf.set(name, p); }
    return p;
  };
  const width = () => plotWidth(root);
  const fetchSeries = async (name: string, fields: string[] | undefined, r: Range) =>
    api.recordingSeries(id, name, { max_points: pointsFor(width(), fields?.length ?? 4, MAX_POINTS), fields, ...(r ? { t0: r[0] + t0, t1: r[1] + t0 } : {}) });
  const addPlot = async (host: HTMLElement, series: string, wanted: string[] | undefined, build: (c: Columns) => PlotSpec | null) => {
    if (!rec.series.includes(series)) return;
    try {
      // ask only for columns this recording's format has (an IMU log has no baseline, no volts)
      let fields = wanted;
      if (wanted) {
        const have = new Set(await seriesColumns(series));
        fields = wanted.filter((f) => have.has(f));
        if (fields.length === 0) return;
      }
      const key = `${series}:${fields?.join(',') ?? '*'}`;
      const c = cache.get(key) ?? (await fetchSeries(series, fields, null));
      cache.set(key, c);
      const spec = build(c);
      if (!spec || signal.aborted) return;
      const p = new PlotPanel(spec);
      host.append(p.el);
      await p.render();
      link.add(p);
      panels.push({ panel: { p, build }, series, fields });
    } catch (e) { showError(host, e); }
  };
  let refetchSeq = 0;
  const refetch = async (r: Range) => {
    const my = ++refetchSeq; // a newer window (or reset) supersedes this one
    for (const { panel, series, fields } of panels) {
      try {
        const c = await fetchSeries(series, fields, r);
        if (my !== refetchSeq || signal.aborted) return;
        const spec = panel.build(c);
        if (spec) await panel.p.render(link.applyRange(spec));
      } catch { /* keep the overview */ }
    }
  };
  onThemeChange(() => { if (!signal.aborted) void refetch(link.range); });

  const warned = checksBox(recordingWarnings(rec.report as Json | undefined));
  if (warned) status.append(warned);
  const notes = reportNotes(rec.report as Json | undefined);
  if (notes.length)
    put(section('Notes from the processing', h('ul', { id: 'report-notes' }, notes.map((n) => h('li', {}, n)))));
  const syncHost = h('div', {});
  if (isImuLogReport(rec.report as Json | undefined))
    put(section('Time base of the IMU log', kvTable(imuLogSyncRows(rec.report as Json | undefined))));
  const syncInfo: SyncInfo = {
    first_pps_t_gps_s: sync.first_pps_t_gps_s as number | undefined,
    last_pps_t_gps_s: sync.last_pps_t_gps_s as number | undefined,
    marker_t_gps_s: sync.marker_t_gps_s as number | undefined,
  };
  if (!isImuLogReport(rec.report as Json | undefined)) put(section('Time synchronisation', kvTable([
    ['first DAQ sample (GPS week / SoW)', `${sync.daq_first_sample_gps_week ?? '–'} / ${fmt(sync.daq_first_sample_gps_sow as number, 4)} s`],
    ['leap seconds (GPS − UTC)', `${sync.gps_minus_utc_s ?? '–'} s`],
    ['DAQ clock error', `${fmt(sync.daq_clock_ppm as number, 2)} ppm (rate ${fmt(sync.rate_hz as number, 6)} Hz, nominal ${sync.nominal_rate_hz ?? '–'} Hz)`],
    ['PPS edges used / missing / swallowed by marker', `${sync.n_pps ?? '–'} / ${sync.n_pps_missing ?? '–'} / ${sync.n_pps_swallowed ?? '–'}`],
    ['marker (GPS week / SoW)', `${sync.marker_gps_week ?? '–'} / ${fmt(sync.marker_gps_sow as number, 4)} s`],
    ['clock fit residual RMS / max', `${fmt((sync.residual_rms_s as number) * 1000, 3)} ms / ${fmt((sync.residual_max_abs_s as number) * 1000, 3)} ms`],
  ]), syncHost));
  await addPlot(syncHost, 'time_reference', undefined, (c) => timeReferenceSpec(c, syncInfo, t0, theme()));
  const ppsT = sync.pps_t_gps_s;
  const res = sync.residuals_s;
  if (Array.isArray(ppsT) && Array.isArray(res)) {
    const p = new PlotPanel(clockResidualSpec(ppsT as number[], res as number[], t0, theme()));
    syncHost.append(p.el);
    await p.render();
    link.add(p);
  }

  const calHost = h('div', {});
  const biasRows = calibrationRows(rec.report?.calibration as Json | undefined);
  const temp = obj(cal.temperature_degC);
  if (typeof temp.min === 'number')
    biasRows.push(['temperature', `${fmt(temp.min as number, 2)} … ${fmt(temp.max as number, 2)} °C (mean ${fmt(temp.mean as number, 2)} °C)`]);
  put(section('Calibration', kvTable(biasRows, 'Turn-on biases estimated in the rest phase'), calHost));
  await addPlot(calHost, 'imu', ['temperature_degC'], (c) => channelsSpec(c, ['temperature_degC'], 'temperature', 'T (°C)', '°C', 'temperature', t0, theme()));

  const gpsHost = h('div', {});
  put(section('GPS quality', gpsHost));
  for (const [kind, info] of Object.entries(gps)) {
    gpsHost.append(kvTable(gpsQualityRows(info, t0), kind.replace(/_/g, ' ')));
    await addPlot(gpsHost, `gps_${kind}`, ['q'], (c) => gpsQualitySpec(c, kind, t0, theme()));
    if (obj(info).two_antennas !== false)
      await addPlot(gpsHost, `gps_${kind}`, ['baseline_error_m'], (c) => baselineErrorSpec(c, kind, t0, theme()));
  }

  const imuHost = h('div', {});
  put(section('Raw IMU channels', imuHost));
  try {
    const cols = (await api.recordingSeriesColumns(id, 'imu')).columns;
    const volts = cols.filter((c) => c.endsWith('_V') && c !== 'temperature_V');
    const acc2 = cols.filter((c) => /^f_[xyz]_m_s2$/.test(c));
    const rates = cols.filter((c) => /^omega_[xyz]_deg_s$/.test(c));
    if (volts.length) await addPlot(imuHost, 'imu', volts, (c) => channelsSpec(c, volts, 'raw sensor outputs', 'u (V)', 'V', 'imu_volts', t0, theme()));
    if (acc2.length) await addPlot(imuHost, 'imu', acc2, (c) => channelsSpec(c, acc2, 'specific force (calibrated)', 'f (m/s²)', 'm/s²', 'imu_specific_force', t0, theme()));
    if (rates.length) await addPlot(imuHost, 'imu', rates, (c) => channelsSpec(c, rates, 'angular rate (calibrated)', 'ω (deg/s)', 'deg/s', 'imu_rates', t0, theme()));
    const attitude = cols.filter((c) => c === 'roll_deg' || c === 'pitch_deg');
    if (attitude.length) {
      await addPlot(imuHost, 'imu', attitude, (c) => channelsSpec(c, attitude, 'roll and pitch (gyros, held to the road grade): the specific force is levelled with them', 'angle (deg)', 'deg', 'imu_attitude', t0, theme()));
    }
  } catch (e) { showError(imuHost, e); }
  if (!imuHost.childElementCount) imuHost.closest('section')?.remove();
  if (!signal.aborted) await link.start(parseHash(location.hash).query);
}
