/** Side-by-side metrics with the difference to a baseline solution. Pure. */
import type { Json, Metrics, SweepResultDoc } from '../api/types';
import { metricAt } from './diagnostics';

/**
 * How a metric's change is judged: `lowerIsBetter` (errors), or closeness to `target` (an honest
 * filter's NIS/dof is 1, 95.4 % of its errors lie within 2 sigma); neither = neutral (counts).
 */
export interface MetricKey { key: string; label: string; unit: string; lowerIsBetter: boolean; target?: number; count?: boolean }

export const METRIC_KEYS: MetricKey[] = [
  { key: 'horizontal_rms_m', label: 'horizontal error RMS, while driving', unit: 'm', lowerIsBetter: true },
  { key: 'horizontal_p95_m', label: 'horizontal error 95 %, while driving', unit: 'm', lowerIsBetter: true },
  { key: 'horizontal_max_m', label: 'horizontal error max, while driving', unit: 'm', lowerIsBetter: true },
  { key: 'heading_rms_deg', label: 'heading error RMS, while driving', unit: 'deg', lowerIsBetter: true },
  { key: 'velocity_rms_m_s', label: 'velocity error RMS, while driving', unit: 'm/s', lowerIsBetter: true },
  { key: 'ins_horizontal_rms_m', label: 'INS alone horizontal RMS, while driving', unit: 'm', lowerIsBetter: true },
  { key: 'ins_horizontal_max_m', label: 'INS alone horizontal max, while driving', unit: 'm', lowerIsBetter: true },
  { key: 'n_updates', label: 'GPS updates used', unit: '', lowerIsBetter: false, count: true },
  { key: 'n_scored', label: 'samples scored (while driving)', unit: '', lowerIsBetter: false, count: true },
  // forward filter of a smoothed solution (the smoothed figures are the rows above)
  { key: 'forward.horizontal_rms_m', label: 'forward filter horizontal RMS, while driving', unit: 'm', lowerIsBetter: true },
  { key: 'forward.horizontal_p95_m', label: 'forward filter horizontal 95 %, while driving', unit: 'm', lowerIsBetter: true },
  { key: 'forward.heading_rms_deg', label: 'forward filter heading RMS, while driving', unit: 'deg', lowerIsBetter: true },
  // without truth: the errors at the carrier-phase epochs the filter did not use (fusion/evaluation/withheld.py)
  { key: 'withheld.fused.rms_m', label: 'withheld epochs RMS', unit: 'm', lowerIsBetter: true },
  { key: 'withheld.fused.p95_m', label: 'withheld epochs 95 %', unit: 'm', lowerIsBetter: true },
  { key: 'withheld.fused.max_m', label: 'withheld epochs max', unit: 'm', lowerIsBetter: true },
  { key: 'withheld.forward.rms_m', label: 'withheld epochs RMS, forward filter', unit: 'm', lowerIsBetter: true },
  { key: 'withheld.forward.max_m', label: 'withheld epochs max, forward filter', unit: 'm', lowerIsBetter: true },
  // diagnostics (fusion/evaluation/metrics.py): an honest filter has NIS/dof ~ 1 and 95.4 % within 2 sigma
  { key: 'diagnostics.sigma_honesty.within_1_sigma', label: 'within 1 σ (68.3 % expected)', unit: '%', lowerIsBetter: false, target: 68.27 },
  { key: 'diagnostics.sigma_honesty.within_2_sigma', label: 'within 2 σ (95.4 % expected)', unit: '%', lowerIsBetter: false, target: 95.45 },
  { key: 'diagnostics.nis.mean_nis_over_dof', label: 'NIS / dof (1 expected)', unit: '', lowerIsBetter: false, target: 1 },
  { key: 'diagnostics.nis.fraction_outside_95', label: 'NIS outside χ² 95 % (5 % expected)', unit: '%', lowerIsBetter: false, target: 5 },
  { key: 'nis_mean', label: 'mean NIS (dof expected)', unit: '', lowerIsBetter: false },
];

/** Keys never shown as metrics (identifiers, times and versions, not figures of merit). */
const NOT_METRICS = new Set(['filter_start_t_gps_s', 'fusion_version']);

const UNIT_SUFFIXES: [RegExp, string][] = [[/_m_s2$/, 'm/s²'], [/_m_s$/, 'm/s'], [/_deg_s$/, 'deg/s'], [/_deg$/, 'deg'], [/_m$/, 'm'], [/_s$/, 's'], [/_ppm$/, 'ppm']];

/** A readable label and unit for a metric key the table does not know: "max_gap_s" -> "max gap", "s". */
export function humanKey(key: string): { label: string; unit: string; count: boolean } {
  let k = key;
  let unit = '';
  for (const [re, u] of UNIT_SUFFIXES) if (re.test(k)) { k = k.replace(re, ''); unit = u; break; }
  const label = k.replace(/^n_/, 'number of ').replace(/[._]+/g, ' ').replace(/\brms\b/g, 'RMS').replace(/\bnis\b/gi, 'NIS').trim();
  return { label, unit, count: /^n_/.test(key) };
}

/**
 * Verdict of a cell against the baseline: "better", "worse" or "" (neutral). Errors: lower is
 * better; metrics with a target: closer to it is better (NIS/dof 1.17 beats 6.7e-6).
 */
export function deltaClass(row: Pick<MetricKey, 'lowerIsBetter' | 'target'>, value: number | null, baseline: number | null): '' | 'better' | 'worse' {
  if (value === null || baseline === null || value === baseline) return '';
  if (row.target !== undefined) {
    const dv = Math.abs(value - row.target);
    const db = Math.abs(baseline - row.target);
    if (Math.abs(dv - db) <= 1e-12 * Math.max(1, Math.abs(row.target))) return '';
    return dv < db ? 'better' : 'worse';
  }
  if (!row.lowerIsBetter) return '';
  return value < baseline ? 'better' : 'worse';
}

/** Metrics shown as percent are fractions in the API. */
const PERCENT = new Set(METRIC_KEYS.filter((m) => m.unit === '%').map((m) => m.key));

function valueOf(m: Metrics | null | undefined, key: string): number | null {
  const v = metricAt(m, key);
  if (typeof v !== 'number' || !Number.isFinite(v)) return null;
  return PERCENT.has(key) ? 100 * v : v;
}

export interface MetricCell { value: number | null; delta: number | null }

/** Rows = metrics (known ones first, then any other numeric key), columns = solutions. */
export function metricsMatrix(
  sols: { id: string; metrics: Metrics | null }[],
  baselineId: string | null,
): (MetricKey & { cells: MetricCell[] })[] {
  const known = new Set(METRIC_KEYS.map((m) => m.key));
  const extra = [...new Set(sols.flatMap((s) => Object.entries(s.metrics ?? {}).filter(([k, v]) => typeof v === 'number' && !known.has(k) && !NOT_METRICS.has(k)).map(([k]) => k)))].sort();
  const keys: MetricKey[] = [...METRIC_KEYS, ...extra.map((k) => ({ key: k, ...humanKey(k), lowerIsBetter: false }))];
  const base = sols.find((s) => s.id === baselineId);
  return keys
    .map((mk) => ({
      ...mk,
      cells: sols.map((s) => {
        const value = valueOf(s.metrics, mk.key);
        const b = valueOf(base?.metrics, mk.key);
        const delta = value !== null && b !== null ? value - b : null;
        return { value, delta };
      }),
    }))
    .filter((row) => row.cells.some((c) => c.value !== null));
}

/** The metrics a parallel-coordinates plot of solutions shows (the sweep page's names). */
const PARCOORDS_METRICS: [string, string][] = [
  ['withheld_rms_m', 'withheld.fused.rms_m'],
  ['horizontal_rms_m', 'horizontal_rms_m'],
  ['heading_rms_deg', 'heading_rms_deg'],
  ['within_2_sigma', 'diagnostics.sigma_honesty.within_2_sigma'],
  ['nis_mean_over_dof', 'diagnostics.nis.mean_nis_over_dof'],
];

/**
 * Any chosen solutions as the rows of a sweep result (for the sweep page's parallel
 * coordinates): one axis per configuration key that differs, one per metric.
 */
export function solutionsAsSweep(
  sols: { id: string; metrics: Metrics | null }[],
  diff: { key: string; values: unknown[]; differs: boolean }[],
): SweepResultDoc {
  const params = diff.filter((r) => r.differs).map((r) => r.key);
  return {
    kind: 'grid', params, metrics: PARCOORDS_METRICS.map(([k]) => k), metric_goal: {}, reference: '',
    base: {}, n_runs: sols.length, n_failed: 0, elapsed_s: 0, prepare_s: 0, configs_per_s: 0,
    rows: sols.map((s, index) => ({
      index,
      values: Object.fromEntries(diff.filter((r) => r.differs).map((r) => [r.key, (r.values[index] ?? null) as Json])),
      config: {},
      metrics: Object.fromEntries(PARCOORDS_METRICS.map(([name, path]) => {
        const v = metricAt(s.metrics, path);
        return [name, typeof v === 'number' && Number.isFinite(v) ? v : null];
      })),
      elapsed_s: 0,
      error: null,
    })),
  };
}
