import type { PlotSpec } from './types';
import { HELPER_PREFIX } from './types';

function axisTitle(t: unknown, fallback: string): string {
  if (typeof t === 'string') return t;
  if (t && typeof t === 'object' && 'text' in t && typeof (t as { text: unknown }).text === 'string')
    return (t as { text: string }).text;
  return fallback;
}

function csvCell(v: unknown): string {
  if (typeof v === 'number') return Number.isFinite(v) ? String(v) : '';
  if (v === null || v === undefined) return '';
  const s = String(v);
  return /[",\n]/.test(s) ? `"${s.replace(/"/g, '""')}"` : s;
}

/**
 * The data of a plot as CSV in long form: one row per point, columns trace, x, y, with the
 * axis titles (and their units) as headers. Helper traces (cursor, band lower edges) are left out.
 */
export function specToCsv(spec: PlotSpec): string {
  // parallel coordinates: one column per axis, one row per line
  const pc = spec.data.find((t) => (t as { type?: string }).type === 'parcoords') as { dimensions?: { label: string; values: ArrayLike<unknown> }[] } | undefined;
  if (pc?.dimensions?.length) {
    const dims = pc.dimensions;
    const out = [dims.map((d) => csvCell(d.label.replace(/ \(log\)$/, ' (log10)'))).join(',')];
    const n = Math.min(...dims.map((d) => d.values.length));
    for (let i = 0; i < n; i++) out.push(dims.map((d) => csvCell(d.values[i])).join(','));
    return out.join('\n') + '\n';
  }
  const xt = axisTitle(spec.layout.xaxis?.title, 'x');
  const yt = axisTitle(spec.layout.yaxis?.title, 'y');
  const lines = [['trace', xt, yt].map(csvCell).join(',')];
  for (const tr of spec.data) {
    const t = tr as { name?: string; x?: ArrayLike<unknown>; y?: ArrayLike<unknown> };
    const name = t.name ?? '';
    if (name.startsWith(HELPER_PREFIX) || !t.x || !t.y) continue;
    const n = Math.min(t.x.length, t.y.length);
    for (let i = 0; i < n; i++) {
      const y = t.y[i];
      if (typeof y === 'number' && !Number.isFinite(y)) continue; // gaps inserted for display
      lines.push([name, t.x[i], y].map(csvCell).join(','));
    }
  }
  return lines.join('\n') + '\n';
}
