/** Pure helpers of the linked time axes (no plotly): ranges, the URL window, values at a time. */

export type Range = [number, number] | null;

/** Extract the new x range from a plotly_relayout event; null = autorange; undefined = no x change. */
export function xRangeFromRelayout(ev: Record<string, unknown>): Range | undefined {
  const a = ev['xaxis.range[0]'];
  const b = ev['xaxis.range[1]'];
  if (typeof a === 'number' && typeof b === 'number') return [a, b];
  const r = ev['xaxis.range'];
  if (Array.isArray(r) && typeof r[0] === 'number' && typeof r[1] === 'number') return [r[0], r[1]];
  if (ev['xaxis.autorange'] === true) return null;
  return undefined;
}

/** The `t=a,b` window of a hash query, or null. */
export function rangeFromQuery(q: URLSearchParams, key = 't'): Range {
  const parts = (q.get(key) ?? '').split(',').map(Number);
  if (parts.length !== 2 || !parts.every(Number.isFinite)) return null;
  const [a, b] = parts as [number, number];
  return b > a ? [a, b] : null;
}

/** `hash` with its `t` window set (or removed for null), the other parameters kept. */
export function hashWithRange(hash: string, r: Range, key = 't'): string {
  const [path = '', qs = ''] = hash.replace(/^#/, '').split('?', 2);
  const q = new URLSearchParams(qs);
  if (r) q.set(key, `${+r[0].toFixed(3)},${+r[1].toFixed(3)}`);
  else q.delete(key);
  const s = q.toString().replace(/%2C/g, ',');
  return `#${path}${s ? '?' + s : ''}`;
}

/** Union of the finite x values of the traces of several plots (helper traces excluded). */
export function unionRange(xs: ReadonlyArray<ReadonlyArray<number>>): Range {
  let lo = Infinity;
  let hi = -Infinity;
  for (const x of xs) for (const v of x) if (Number.isFinite(v)) { if (v < lo) lo = v; if (v > hi) hi = v; }
  return hi > lo ? [lo, hi] : null;
}

/** Value of a trace at x (nearest sample of a time-sorted trace; NaN outside). */
export function valueAt(x: ReadonlyArray<number>, y: ReadonlyArray<number>, t: number): number {
  const n = x.length;
  if (n === 0 || !(t >= (x[0] as number)) || !(t <= (x[n - 1] as number))) return Number.NaN;
  let lo = 0;
  let hi = n - 1;
  while (hi - lo > 1) {
    const mid = (lo + hi) >> 1;
    if ((x[mid] as number) <= t) lo = mid;
    else hi = mid;
  }
  const i = Math.abs((x[lo] as number) - t) <= Math.abs((x[hi] as number) - t) ? lo : hi;
  return y[i] as number;
}

