/** Pure helpers of the sweep form and the sweep page (fusion/tuning.py result shapes). */
import type { Json, JsonObject, SweepDoc, SweepResultDoc, SweepRow, TuneResultDoc } from '../api/types';

/**
 * The metrics the sweep page plots (parallel coordinates) and shows first in the table.
 * withheld_rms_m exists only without truth: the errors at the carrier-phase epochs the filter
 * did not use, the figure to rank by when the aiding is also the reference.
 */
export const SWEEP_METRICS = ['withheld_rms_m', 'horizontal_rms_m', 'heading_rms_deg', 'within_2_sigma', 'nis_mean_over_dof'] as const;

export type SweepMode = 'grid' | 'random';
export type RandomDist = 'choice' | 'uniform' | 'log_uniform';

export interface SweepEntry {
  key: string;
  values: Json[];
  /** random mode only: draw from the list (choice) or from [min, max] of the list */
  dist?: RandomDist;
}

/** Dotted keys of the numeric (not boolean) settings of a configuration, sorted. */
export function numericKeys(config: JsonObject, prefix = ''): string[] {
  const out: string[] = [];
  for (const [k, v] of Object.entries(config)) {
    const key = prefix + k;
    if (v && typeof v === 'object' && !Array.isArray(v)) out.push(...numericKeys(v, key + '.'));
    else if (typeof v === 'number') out.push(key);
  }
  return out.sort();
}

/** The value at a dotted key, or undefined. */
export function valueAt(config: JsonObject, key: string): Json | undefined {
  let cur: Json | undefined = config;
  for (const p of key.split('.')) {
    if (!cur || typeof cur !== 'object' || Array.isArray(cur)) return undefined;
    cur = (cur as JsonObject)[p];
  }
  return cur;
}

/**
 * "0.1, 1, 5" or "0.1 1 5" -> [0.1, 1, 5]; a JSON list ('[["position"], ["position","heading"]]')
 * is taken as is; words become strings. Throws naming the bad item.
 */
export function parseValueList(text: string): Json[] {
  const t = text.trim();
  if (!t) throw new Error('give at least one value');
  if (t.startsWith('[')) {
    let v: unknown;
    try { v = JSON.parse(t); } catch { throw new Error(`not a JSON list: ${t.slice(0, 40)}`); }
    if (!Array.isArray(v) || v.length === 0) throw new Error('the JSON list is empty');
    return v as Json[];
  }
  return t.split(/[\s,;]+/).filter(Boolean).map((s) => {
    if (/^(true|false)$/i.test(s)) return s.toLowerCase() === 'true';
    const n = Number(s);
    if (Number.isFinite(n)) return n;
    if (/^[A-Za-z_][A-Za-z0-9_-]*$/.test(s)) return s;
    throw new Error(`not a number: ${s}`);
  });
}

/** Number of configurations a grid over these entries runs. */
export function gridSize(entries: SweepEntry[]): number {
  return entries.reduce((n, e) => n * e.values.length, entries.length ? 1 : 0);
}

/** The sweep document of POST /recordings/{id}/sweeps; throws on duplicates / bad ranges. */
export function buildSweepDoc(base: JsonObject, entries: SweepEntry[], mode: SweepMode, n = 20, seed = 1): SweepDoc {
  if (!entries.length) throw new Error('choose at least one setting to vary');
  const seen = new Set<string>();
  for (const e of entries) {
    if (seen.has(e.key)) throw new Error(`${e.key} is listed twice`);
    seen.add(e.key);
    if (!e.values.length) throw new Error(`${e.key}: give at least one value`);
  }
  if (mode === 'grid') return { base, grid: Object.fromEntries(entries.map((e) => [e.key, e.values])) };
  if (!Number.isInteger(n) || n < 1) throw new Error('n must be a positive integer');
  if (!Number.isInteger(seed) || seed < 0) throw new Error('seed must be an integer >= 0');
  const random: SweepDoc['random'] = {};
  for (const e of entries) {
    const dist = e.dist ?? 'choice';
    if (dist === 'choice') { random[e.key] = { choice: e.values }; continue; }
    const nums = e.values.filter((v): v is number => typeof v === 'number');
    if (nums.length !== e.values.length || nums.length < 2) throw new Error(`${e.key}: ${dist} needs two numbers (lo, hi)`);
    const lo = Math.min(...nums);
    const hi = Math.max(...nums);
    if (dist === 'log_uniform' && lo <= 0) throw new Error(`${e.key}: log_uniform needs lo > 0`);
    random[e.key] = dist === 'log_uniform' ? { log_uniform: [lo, hi] } : { uniform: [lo, hi] };
  }
  return { base, random, n, seed };
}

/** Sort column of the sweep table: 'index', 'values.<dotted key>' or 'metrics.<name>'. */
export function cellValue(row: SweepRow, column: string): Json | undefined {
  if (column === 'index') return row.index;
  if (column.startsWith('values.')) return row.values[column.slice(7)];
  if (column.startsWith('metrics.')) return row.metrics?.[column.slice(8)] ?? null;
  return undefined;
}

/** Rows sorted by a column; missing values (failed runs, null metrics) last in both directions. */
export function sortRows(rows: SweepRow[], column: string, descending = false): SweepRow[] {
  const key = (r: SweepRow) => {
    const v = cellValue(r, column);
    return v === null || v === undefined || (typeof v === 'number' && !Number.isFinite(v)) ? null : v;
  };
  return [...rows].sort((a, b) => {
    const va = key(a);
    const vb = key(b);
    if (va === null || vb === null) return va === vb ? a.index - b.index : va === null ? 1 : -1;
    let c: number;
    if (typeof va === 'number' && typeof vb === 'number') c = va - vb;
    else c = JSON.stringify(va).localeCompare(JSON.stringify(vb));
    if (c === 0) return a.index - b.index;
    return descending ? -c : c;
  });
}

export interface ParcoordsDimension {
  label: string;
  values: number[];
  tickvals?: number[];
  ticktext?: string[];
  /** true when the axis is log10 of the value (values spanning > 1 decade, all > 0) */
  log?: boolean;
}

/**
 * One axis per varied key and per plotted metric, over the rows whose run succeeded. Numeric
 * keys spanning more than a decade are plotted as log10 (ticks show the values); non-numeric
 * values (lists, words) become categories 0..k-1 with their text as ticks.
 */
export function parcoordsDimensions(result: SweepResultDoc, metrics: readonly string[] = SWEEP_METRICS): { dims: ParcoordsDimension[]; rows: SweepRow[] } {
  const rows = result.rows.filter((r) => r.metrics !== null);
  const dims: ParcoordsDimension[] = [];
  for (const k of result.params) {
    const vals = rows.map((r) => r.values[k]);
    if (vals.every((v) => typeof v === 'number')) {
      const nums = vals as number[];
      const pos = nums.every((v) => v > 0);
      const span = pos && nums.length ? Math.max(...nums) / Math.min(...nums) : 1;
      if (pos && span > 10) {
        const uniq = [...new Set(nums)].sort((a, b) => a - b);
        const ticks = uniq.length <= 8 ? uniq : decades(Math.min(...nums), Math.max(...nums));
        dims.push({ label: `${k} (log)`, values: nums.map(Math.log10), log: true, tickvals: ticks.map(Math.log10), ticktext: ticks.map((v) => fmtShort(v)) });
      } else dims.push({ label: k, values: nums });
    } else {
      const texts = vals.map((v) => JSON.stringify(v ?? null));
      const cats = [...new Set(texts)].sort();
      dims.push({ label: k, values: texts.map((t) => cats.indexOf(t)), tickvals: cats.map((_, i) => i), ticktext: cats });
    }
  }
  for (const m of metrics) {
    const vals = rows.map((r) => r.metrics?.[m]);
    if (!vals.some((v) => typeof v === 'number')) continue;
    dims.push({ label: m, values: vals.map((v) => (typeof v === 'number' ? v : Number.NaN)) });
  }
  return { dims, rows };
}

function decades(lo: number, hi: number): number[] {
  const out: number[] = [];
  for (let e = Math.floor(Math.log10(lo)); e <= Math.ceil(Math.log10(hi)); e++) out.push(10 ** e);
  return out;
}

export function fmtShort(v: number): string {
  if (v === 0) return '0';
  const a = Math.abs(v);
  return a >= 1e4 || a < 1e-3 ? v.toExponential(1) : String(Number(v.toPrecision(3)));
}

export interface TuneRow {
  key: string;
  before: number | null;
  found: number | null;
  ratio: number | null;
  bounds: [number, number] | null;
  atBound: boolean;
}

/** One line per tuned parameter: base value, value found, found/before, bounds, at a bound. */
export function tuneRows(t: TuneResultDoc): TuneRow[] {
  return t.params.map((key) => {
    const before = typeof t.values_before[key] === 'number' ? t.values_before[key] : null;
    const found = typeof t.values[key] === 'number' ? t.values[key] : null;
    return {
      key, before, found,
      ratio: before !== null && found !== null && before !== 0 ? found / before : null,
      bounds: t.bounds[key] ?? null,
      atBound: t.at_bound.includes(key),
    };
  });
}

export function isTuneResult(r: SweepResultDoc | TuneResultDoc | null): r is TuneResultDoc {
  return r !== null && 'values_before' in r;
}
