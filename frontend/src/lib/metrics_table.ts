/** Side-by-side metrics with the difference to a baseline solution. Pure. */
import type { Metrics } from '../api/types';

export const METRIC_KEYS: { key: string; label: string; unit: string; lowerIsBetter: boolean }[] = [
  { key: 'horizontal_rms_m', label: 'horizontal RMS', unit: 'm', lowerIsBetter: true },
  { key: 'horizontal_p95_m', label: 'horizontal 95 %', unit: 'm', lowerIsBetter: true },
  { key: 'horizontal_max_m', label: 'horizontal max', unit: 'm', lowerIsBetter: true },
  { key: 'heading_rms_deg', label: 'heading RMS', unit: 'deg', lowerIsBetter: true },
  { key: 'velocity_rms_m_s', label: 'velocity RMS', unit: 'm/s', lowerIsBetter: true },
  { key: 'ins_horizontal_rms_m', label: 'INS alone RMS', unit: 'm', lowerIsBetter: true },
  { key: 'n_updates', label: 'updates', unit: '', lowerIsBetter: false },
];

export interface MetricCell { value: number | null; delta: number | null }

/** Rows = metrics (known ones first, then any other numeric key), columns = solutions. */
export function metricsMatrix(
  sols: { id: string; metrics: Metrics | null }[],
  baselineId: string | null,
): { key: string; label: string; unit: string; cells: MetricCell[] }[] {
  const known = new Set(METRIC_KEYS.map((m) => m.key));
  const extra = [...new Set(sols.flatMap((s) => Object.entries(s.metrics ?? {}).filter(([k, v]) => typeof v === 'number' && !known.has(k)).map(([k]) => k)))].sort();
  const keys = [...METRIC_KEYS, ...extra.map((k) => ({ key: k, label: k, unit: '', lowerIsBetter: true }))];
  const base = sols.find((s) => s.id === baselineId);
  return keys
    .map(({ key, label, unit }) => ({
      key, label, unit,
      cells: sols.map((s) => {
        const v = s.metrics?.[key];
        const value = typeof v === 'number' && Number.isFinite(v) ? v : null;
        const b = base?.metrics?.[key];
        const delta = value !== null && typeof b === 'number' && Number.isFinite(b) ? value - b : null;
        return { value, delta };
      }),
    }))
    .filter((row) => row.cells.some((c) => c.value !== null));
}
