/** Side-by-side metrics with the difference to a baseline solution. Pure. */
import type { Metrics } from '../api/types';
import { metricAt } from './diagnostics';

export const METRIC_KEYS: { key: string; label: string; unit: string; lowerIsBetter: boolean }[] = [
  { key: 'horizontal_rms_m', label: 'horizontal RMS', unit: 'm', lowerIsBetter: true },
  { key: 'horizontal_p95_m', label: 'horizontal 95 %', unit: 'm', lowerIsBetter: true },
  { key: 'horizontal_max_m', label: 'horizontal max', unit: 'm', lowerIsBetter: true },
  { key: 'heading_rms_deg', label: 'heading RMS', unit: 'deg', lowerIsBetter: true },
  { key: 'velocity_rms_m_s', label: 'velocity RMS', unit: 'm/s', lowerIsBetter: true },
  { key: 'ins_horizontal_rms_m', label: 'INS alone RMS', unit: 'm', lowerIsBetter: true },
  { key: 'n_updates', label: 'updates', unit: '', lowerIsBetter: false },
  // forward filter of a smoothed solution (the smoothed figures are the rows above)
  { key: 'forward.horizontal_rms_m', label: 'forward filter horizontal RMS', unit: 'm', lowerIsBetter: true },
  { key: 'forward.horizontal_p95_m', label: 'forward filter horizontal 95 %', unit: 'm', lowerIsBetter: true },
  { key: 'forward.heading_rms_deg', label: 'forward filter heading RMS', unit: 'deg', lowerIsBetter: true },
  // without truth: the errors at the carrier-phase epochs the filter did not use (fusion/withheld.py)
  { key: 'withheld.fused.rms_m', label: 'withheld epochs RMS', unit: 'm', lowerIsBetter: true },
  { key: 'withheld.fused.p95_m', label: 'withheld epochs 95 %', unit: 'm', lowerIsBetter: true },
  { key: 'withheld.fused.max_m', label: 'withheld epochs max', unit: 'm', lowerIsBetter: true },
  { key: 'withheld.forward.rms_m', label: 'withheld epochs RMS, forward filter', unit: 'm', lowerIsBetter: true },
  { key: 'withheld.forward.max_m', label: 'withheld epochs max, forward filter', unit: 'm', lowerIsBetter: true },
  // diagnostics (fusion/metrics.py): an honest filter has NIS/dof ~ 1 and 95.4 % within 2 sigma
  { key: 'diagnostics.sigma_honesty.within_1_sigma', label: 'within 1 σ (68.3 % expected)', unit: '%', lowerIsBetter: false },
  { key: 'diagnostics.sigma_honesty.within_2_sigma', label: 'within 2 σ (95.4 % expected)', unit: '%', lowerIsBetter: false },
  { key: 'diagnostics.nis.mean_nis_over_dof', label: 'NIS / dof (1 expected)', unit: '', lowerIsBetter: true },
  { key: 'diagnostics.nis.fraction_outside_95', label: 'NIS outside χ² 95 % (5 % expected)', unit: '%', lowerIsBetter: true },
];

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
): { key: string; label: string; unit: string; lowerIsBetter: boolean; cells: MetricCell[] }[] {
  const known = new Set(METRIC_KEYS.map((m) => m.key));
  const extra = [...new Set(sols.flatMap((s) => Object.entries(s.metrics ?? {}).filter(([k, v]) => typeof v === 'number' && !known.has(k)).map(([k]) => k)))].sort();
  const keys = [...METRIC_KEYS, ...extra.map((k) => ({ key: k, label: k, unit: '', lowerIsBetter: true }))];
  const base = sols.find((s) => s.id === baselineId);
  return keys
    .map(({ key, label, unit, lowerIsBetter }) => ({
      key, label, unit, lowerIsBetter,
      cells: sols.map((s) => {
        const value = valueOf(s.metrics, key);
        const b = valueOf(base?.metrics, key);
        const delta = value !== null && b !== null ? value - b : null;
        return { value, delta };
      }),
    }))
    .filter((row) => row.cells.some((c) => c.value !== null));
}
