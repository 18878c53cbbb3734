/**
 * Sweeps and autotuning of one recording: the form on the recording page, the list of runs, and
 * the sweep page (parallel coordinates of varied values vs metrics, sortable rows, solutions of
 * chosen rows; for autotune the values found and the innovation log-likelihood before / after).
 */
import { api } from '../api/client';
import type { ConfigDefaults, JsonObject, Sweep, SweepResultDoc, TuneResultDoc } from '../api/types';
import {
  buildSweepDoc, cellValue, fmtShort, gridSize, isTuneResult, numericKeys,
  parseValueList, sortRows, SWEEP_METRICS, tuneRows, valueAt, type RandomDist, type SweepEntry, type SweepMode,
} from '../lib/sweep';
import { parcoordsSpec } from '../plots/sweep';
import { fmt } from '../plots/util';
import { clear, fmtDate, h } from '../ui/dom';
import { PlotPanel } from '../ui/plot';
import { currentTheme } from '../ui/theme';
import { kvTable, section, showError, statusBadge } from './common';
import { watchJob } from './jobwatch';

let rowSeq = 0;

function parseBase(text: string): JsonObject {
  const t = text.trim();
  if (!t) return {};
  const v = JSON.parse(t) as unknown;
  if (!v || typeof v !== 'object' || Array.isArray(v)) throw new Error('the base configuration must be a JSON object');
  return v as JsonObject;
}

export function sweepForm(recordingId: string, defaults: ConfigDefaults): HTMLElement {
  const keys = numericKeys(defaults.config);
  const rowsHost = h('div', { id: 'sweep-rows' });
  const mode = h('select', { id: 'sweep-mode' }, h('option', { value: 'grid' }, 'grid (every combination)'), h('option', { value: 'random' }, 'random (n draws)'));
  const n = h('input', { id: 'sweep-n', type: 'number', min: '1', max: '500', step: '1', value: '20' });
  const seed = h('input', { id: 'sweep-seed', type: 'number', min: '0', step: '1', value: '1' });
  const randomFields = h('span', { hidden: true }, h('label', { for: 'sweep-n' }, 'n'), n, h('label', { for: 'sweep-seed' }, 'seed'), seed);
  const name = h('input', { id: 'sweep-name', type: 'text', placeholder: 'q x rate', maxlength: 200 });
  const base = h('textarea', { id: 'sweep-base', rows: 2, placeholder: '{"observations": ["position", "heading"]}' });
  const count = h('span', { id: 'sweep-count', class: 'muted' });
  const msg = h('div', { id: 'sweep-error', 'aria-live': 'polite' });
  const rows: { key: HTMLSelectElement; values: HTMLInputElement; dist: HTMLSelectElement; el: HTMLElement }[] = [];

  const entries = (): SweepEntry[] => rows.map((r) => ({ key: r.key.value, values: parseValueList(r.values.value), dist: r.dist.value as RandomDist }));
  const updCount = () => {
    try {
      count.textContent = mode.value === 'grid' ? `${gridSize(entries())} configurations` : `${n.value} configurations`;
    } catch { count.textContent = ''; }
  };
  const addRow = (key: string, values: string) => {
    const k = ++rowSeq;
    const keySel = h('select', { id: `sweep-key-${k}`, class: 'sweep-key' }, keys.map((x) => h('option', { value: x, selected: x === key }, x)));
    const vals = h('input', { id: `sweep-values-${k}`, class: 'sweep-values', type: 'text', value: values, placeholder: '0.1, 1, 5' });
    const dist = h('select', { class: 'sweep-dist', 'aria-label': 'distribution', hidden: mode.value !== 'random' },
      h('option', { value: 'choice' }, 'choice of the values'), h('option', { value: 'log_uniform' }, 'log-uniform [min, max]'), h('option', { value: 'uniform' }, 'uniform [min, max]'));
    const hint = h('small', { class: 'muted' }, `default ${JSON.stringify(valueAt(defaults.config, key) ?? null)}`);
    keySel.addEventListener('change', () => { hint.textContent = `default ${JSON.stringify(valueAt(defaults.config, keySel.value) ?? null)}`; });
    const el = h('div', { class: 'row sweep-row' },
      h('label', { for: keySel.id }, 'vary'), keySel, h('label', { for: vals.id }, 'values'), vals, dist, hint,
      h('button', { type: 'button', class: 'secondary small', onclick: () => { el.remove(); rows.splice(rows.findIndex((r) => r.el === el), 1); updCount(); } }, 'Remove'));
    vals.addEventListener('input', updCount);
    rows.push({ key: keySel, values: vals, dist, el });
    rowsHost.append(el);
    updCount();
  };
  mode.addEventListener('change', () => {
    randomFields.hidden = mode.value !== 'random';
    for (const r of rows) r.dist.hidden = mode.value !== 'random';
    updCount();
  });
  n.addEventListener('input', updCount);
  if (keys.includes('noise.q_position_m')) addRow('noise.q_position_m', '0.5, 5, 50');
  if (keys.includes('update.every_s')) addRow('update.every_s', '1, 4');
  if (!rows.length && keys[0]) addRow(keys[0], '');

  const start = h('button', { type: 'button', id: 'sweep-start' }, 'Start sweep');
  start.addEventListener('click', async () => {
    clear(msg);
    try {
      const doc = buildSweepDoc(parseBase(base.value), entries(), mode.value as SweepMode, Number(n.value), Number(seed.value));
      start.disabled = true;
      const sw = await api.createSweep(recordingId, name.value.trim(), doc);
      location.hash = `#/sweeps/${sw.id}`;
    } catch (e) { showError(msg, e); } finally { start.disabled = false; }
  });
  const maxEval = h('input', { id: 'autotune-max', type: 'number', min: '2', max: '2000', step: '1', value: '60' });
  const method = h('select', { id: 'autotune-method' }, h('option', { value: 'Nelder-Mead' }, 'Nelder-Mead'), h('option', { value: 'L-BFGS-B' }, 'L-BFGS-B'));
  const tune = h('button', { type: 'button', id: 'autotune-start', class: 'secondary' }, 'Autotune noise');
  tune.addEventListener('click', async () => {
    clear(msg);
    try {
      tune.disabled = true;
      const sw = await api.autotune(recordingId, { name: name.value.trim() || 'autotune', base: parseBase(base.value), method: method.value as 'Nelder-Mead' | 'L-BFGS-B', max_evaluations: Number(maxEval.value) });
      location.hash = `#/sweeps/${sw.id}`;
    } catch (e) { showError(msg, e); } finally { tune.disabled = false; }
  });
  return h('div', { id: 'sweep-form' },
    h('h3', {}, 'New sweep'),
    h('div', { class: 'row' }, h('label', { for: 'sweep-name' }, 'Name'), name, h('label', { for: 'sweep-mode' }, 'Mode'), mode, randomFields, count),
    rowsHost,
    h('div', { class: 'row' }, h('button', { type: 'button', class: 'secondary small', id: 'sweep-add', onclick: () => addRow(keys.find((k) => !rows.some((r) => r.key.value === k)) ?? keys[0] ?? '', '') }, 'Add a setting')),
    h('div', { class: 'field' }, h('label', { for: 'sweep-base' }, 'Base configuration (JSON, over the defaults; optional)'), base),
    h('div', { class: 'row' }, start),
    h('h3', {}, 'Autotune (maximum innovation likelihood, needs no truth)'),
    h('div', { class: 'row' }, h('label', { for: 'autotune-method' }, 'method'), method, h('label', { for: 'autotune-max' }, 'max evaluations'), maxEval, tune),
    msg);
}

/** The sweeps of a recording (newest first). */
export async function sweepList(recordingId: string): Promise<HTMLElement> {
  const page = await api.sweeps({ recording_id: recordingId, limit: 50 });
  if (!page.items.length) return h('p', { class: 'muted', id: 'sweep-list' }, 'No sweeps yet.');
  return h('table', { class: 'data', id: 'sweep-list' },
    h('thead', {}, h('tr', {}, ['Name', 'Kind', 'Runs', 'Status', 'Created'].map((c) => h('th', { scope: 'col' }, c)))),
    h('tbody', {}, page.items.map((s) => h('tr', { 'data-id': s.id },
      h('td', {}, h('a', { href: `#/sweeps/${s.id}` }, s.name || s.id.slice(0, 8))), h('td', {}, s.kind),
      h('td', {}, String(s.n_runs ?? '–')), h('td', {}, statusBadge(s.status)), h('td', {}, fmtDate(s.created_at))))));
}

function sweepTable(sw: Sweep, result: SweepResultDoc): HTMLElement {
  const present = (m: string) => result.rows.some((r) => typeof r.metrics?.[m] === 'number');
  const metricCols = [...SWEEP_METRICS, ...result.metrics.filter((m) => !(SWEEP_METRICS as readonly string[]).includes(m))].filter(present);
  const columns = ['index', ...result.params.map((p) => `values.${p}`), ...metricCols.map((m) => `metrics.${m}`)];
  let sortCol = present('withheld_rms_m') ? 'metrics.withheld_rms_m' : 'metrics.horizontal_rms_m';
  let desc = false;
  const selected = new Set<number>();
  const host = h('div', {});
  const out = h('div', { id: 'sweep-solutions', 'aria-live': 'polite' });
  const make = h('button', { type: 'button', id: 'sweep-make-solutions', disabled: true }, 'Create full solutions of the selected rows');
  const updMake = () => { make.disabled = selected.size === 0; make.textContent = `Create full solutions of the selected rows (${selected.size})`; };
  make.addEventListener('click', async () => {
    clear(out);
    try {
      make.disabled = true;
      const r = await api.sweepSolutions(sw.id, [...selected].sort((a, b) => a - b));
      out.append(h('p', {}, 'Queued: ', ...r.items.flatMap((s, i) => [i ? ', ' : '', h('a', { href: `#/solutions/${s.id}` }, s.name)])),
        h('p', {}, h('a', { href: `#/recordings/${sw.recording_id}` }, 'See them on the recording page')));
    } catch (e) { showError(out, e); } finally { updMake(); }
  });
  const label = (c: string) => c === 'index' ? '#' : c.replace(/^(values|metrics)\./, '');
  const cell = (r: SweepResultDoc['rows'][number], c: string) => {
    const v = cellValue(r, c);
    if (typeof v === 'number') return c === 'index' ? String(v) : fmtShort(v);
    return v === null || v === undefined ? '–' : JSON.stringify(v);
  };
  const render = () => {
    clear(host);
    const sorted = sortRows(result.rows, sortCol, desc);
    host.append(h('table', { class: 'data', id: 'sweep-table' },
      h('thead', {}, h('tr', {}, h('th', { scope: 'col' }, ''), columns.map((c) => {
        const on = c === sortCol;
        return h('th', { scope: 'col', 'aria-sort': on ? (desc ? 'descending' : 'ascending') : 'none' },
          h('button', { type: 'button', class: 'linklike', 'data-col': c, onclick: () => { if (sortCol === c) desc = !desc; else { sortCol = c; desc = false; } render(); } },
            label(c), on ? (desc ? ' ▼' : ' ▲') : ''));
      }))),
      h('tbody', {}, sorted.map((r) => {
        const cb = h('input', { type: 'checkbox', 'aria-label': `select row ${r.index}`, checked: selected.has(r.index), disabled: r.metrics === null });
        cb.addEventListener('change', () => { if (cb.checked) selected.add(r.index); else selected.delete(r.index); updMake(); });
        return h('tr', { 'data-index': r.index }, h('td', {}, cb), columns.map((c) => h('td', {}, cell(r, c))),
          r.error ? h('td', { class: 'error-line' }, r.error) : null);
      }))));
  };
  render();
  return h('div', {}, h('div', { class: 'table-scroll' }, host), h('div', { class: 'row' }, make), out);
}

function tuneSection(sw: Sweep, t: TuneResultDoc): HTMLElement {
  const out = h('div', { id: 'sweep-solutions', 'aria-live': 'polite' });
  const mk = (rows: number[], text: string) => h('button', { type: 'button', class: rows.length > 1 ? 'secondary' : '', onclick: async () => {
    clear(out);
    try {
      const r = await api.sweepSolutions(sw.id, rows);
      out.append(h('p', {}, 'Queued: ', ...r.items.flatMap((s, i) => [i ? ', ' : '', h('a', { href: `#/solutions/${s.id}` }, s.name)])));
    } catch (e) { showError(out, e); }
  } }, text);
  const ll = (v: number | null) => (v === null ? '–' : fmt(v, 2));
  const gain = t.log_likelihood_before !== null && t.log_likelihood_after !== null ? t.log_likelihood_after - t.log_likelihood_before : null;
  const metricKeys = [...new Set([...Object.keys(t.metrics_before ?? {}), ...Object.keys(t.metrics_after ?? {})])];
  const num = (v: unknown) => (typeof v === 'number' ? fmtShort(v) : '–');
  return h('div', { id: 'autotune-result' },
    kvTable([
      ['log-likelihood before → after', `${ll(t.log_likelihood_before)} → ${ll(t.log_likelihood_after)}${gain !== null ? ` (${gain >= 0 ? '+' : ''}${fmt(gain, 2)})` : ''}`],
      ['likelihood', t.likelihood], ['method', `${t.method}, ${t.n_evaluations} evaluations, ${fmt(t.elapsed_s, 1)} s`], ['message', t.message],
    ]),
    h('table', { class: 'data', id: 'autotune-values' },
      h('thead', {}, h('tr', {}, ['setting', 'before', 'found', 'found / before', 'bounds', ''].map((c) => h('th', { scope: 'col' }, c)))),
      h('tbody', {}, tuneRows(t).map((r) => h('tr', {},
        h('td', {}, r.key), h('td', {}, num(r.before)), h('td', {}, num(r.found)), h('td', {}, num(r.ratio)),
        h('td', {}, r.bounds ? `${fmtShort(r.bounds[0])} … ${fmtShort(r.bounds[1])}` : '–'),
        h('td', {}, r.atBound ? h('span', { class: 'badge status-failed' }, 'at a bound') : ''))))),
    metricKeys.length ? h('table', { class: 'data', id: 'autotune-metrics' },
      h('thead', {}, h('tr', {}, ['metric', 'base', 'tuned'].map((c) => h('th', { scope: 'col' }, c)))),
      h('tbody', {}, metricKeys.map((k) => h('tr', {}, h('td', {}, k), h('td', {}, num(t.metrics_before?.[k])), h('td', {}, num(t.metrics_after?.[k])))))) : null,
    t.notes.length ? h('ul', {}, t.notes.map((n) => h('li', {}, n))) : null,
    h('div', { class: 'row' }, mk([1], 'Create a solution with the tuned values'), mk([0, 1], 'Create base and tuned solutions')),
    out);
}

export async function sweepView(root: HTMLElement, id: string, signal: AbortSignal): Promise<void> {
  let sw: Sweep;
  try { sw = await api.sweep(id); } catch (e) { showError(root, e); return; }
  root.append(h('h1', {}, sw.name || (sw.kind === 'autotune' ? 'Autotune' : 'Sweep'), ' ', statusBadge(sw.status)),
    h('p', { class: 'muted' }, `${sw.kind} · recording `, h('a', { href: `#/recordings/${sw.recording_id}` }, sw.recording_id.slice(0, 8)),
      ` · ${sw.n_runs ?? '–'} runs · created ${fmtDate(sw.created_at)} · code ${sw.code_version}`));
  const st = h('div', { id: 'sweep-status' });
  root.append(st);
  if (sw.status === 'queued' || sw.status === 'running') {
    if (sw.job) {
      const job = sw.job;
      root.append(h('div', { class: 'row' }, h('button', { type: 'button', class: 'secondary small', id: 'sweep-cancel', onclick: () => void api.cancelJob(job.id).catch(() => undefined) }, 'Cancel')));
      watchJob(job.id, st, signal, () => { if (!signal.aborted) { clear(root); void sweepView(root, id, signal); } });
    }
    return;
  }
  if (sw.job?.error) showError(st, { name: 'Error', message: sw.job.error.message });
  const r = sw.result;
  if (!r) { root.append(h('p', {}, `No result (${sw.status}).`)); return; }
  root.append(h('details', {}, h('summary', {}, 'Specification'), h('pre', {}, JSON.stringify(sw.spec, null, 2))));
  if (isTuneResult(r)) { root.append(section('Autotune result', tuneSection(sw, r))); return; }
  root.append(h('p', {}, `${r.n_runs} runs (${r.n_failed} failed) in ${fmt(r.elapsed_s, 1)} s (${fmt(r.configs_per_s, 1)} configurations / s); errors against ${r.reference}.`));
  const spec = parcoordsSpec(r, currentTheme());
  const plotHost = h('div', {});
  root.append(section('Varied settings vs metrics', plotHost), section('Runs', sweepTable(sw, r)));
  if (spec) {
    const p = new PlotPanel(spec);
    plotHost.append(p.el, h('p', { class: 'muted' }, 'Drag along an axis to select a range; colour = horizontal RMS.'));
    await p.render();
  } else plotHost.append(h('p', {}, 'No successful run to plot.'));
}
