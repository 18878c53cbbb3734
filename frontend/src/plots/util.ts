/** Small numeric helpers shared by the plot builders. All pure. */

export function isFiniteNum(v: number | null | undefined): v is number {
  return typeof v === 'number' && Number.isFinite(v);
}

/** Convert JSON arrays (null for NaN) to number arrays with NaN. */
export function toNumbers(a: ReadonlyArray<number | null | undefined> | undefined): number[] {
  if (!a) return [];
  return a.map((v) => (isFiniteNum(v) ? v : Number.NaN));
}

export function hasFinite(a: ReadonlyArray<number> | undefined): boolean {
  return !!a && a.some((v) => Number.isFinite(v));
}

/** t_gps_s -> seconds since t0. */
export function relTime(t_gps_s: ReadonlyArray<number>, t0_gps_s: number): number[] {
  return t_gps_s.map((t) => t - t0_gps_s);
}

/** Index of the last element <= x in a sorted array (-1 if x precedes all). */
export function bisectRight(xs: ReadonlyArray<number>, x: number): number {
  let lo = 0;
  let hi = xs.length;
  while (lo < hi) {
    const mid = (lo + hi) >> 1;
    if ((xs[mid] as number) <= x) lo = mid + 1;
    else hi = mid;
  }
  return lo - 1;
}

/** Linear interpolation of (xs, ys) at xq; NaN outside [xs[0], xs[n-1]]. xs sorted ascending. */
export function interpAt(xs: ReadonlyArray<number>, ys: ReadonlyArray<number>, xq: number): number {
  const n = xs.length;
  if (n === 0 || !(xq >= (xs[0] as number)) || !(xq <= (xs[n - 1] as number))) return Number.NaN;
  const i = bisectRight(xs, xq);
  if (i >= n - 1) return ys[n - 1] as number;
  const x0 = xs[i] as number;
  const x1 = xs[i + 1] as number;
  const y0 = ys[i] as number;
  const y1 = ys[i + 1] as number;
  if (x1 === x0) return y0;
  return y0 + ((y1 - y0) * (xq - x0)) / (x1 - x0);
}

export function interpMany(
  xs: ReadonlyArray<number>,
  ys: ReadonlyArray<number>,
  xq: ReadonlyArray<number>,
): number[] {
  return xq.map((x) => interpAt(xs, ys, x));
}

/**
 * Break a periodic series (angles in deg) where it wraps, so a line does not sweep across the
 * plot: a NaN point is inserted between samples that jump by more than half a period.
 */
export function gapAtWraps(
  x: ReadonlyArray<number>,
  y: ReadonlyArray<number>,
  period = 360,
): { x: number[]; y: number[] } {
  const ox: number[] = [];
  const oy: number[] = [];
  for (let i = 0; i < y.length; i++) {
    const yi = y[i] as number;
    if (i > 0) {
      const prev = y[i - 1] as number;
      if (Number.isFinite(prev) && Number.isFinite(yi) && Math.abs(yi - prev) > period / 2) {
        ox.push(((x[i - 1] as number) + (x[i] as number)) / 2);
        oy.push(Number.NaN);
      }
    }
    ox.push(x[i] as number);
    oy.push(yi);
  }
  return { x: ox, y: oy };
}

/** Wrap degrees to (-180, 180]: the difference of two headings (a - b) as the short way round. */
export function wrapDiffDeg(d: number): number {
  if (!Number.isFinite(d)) return Number.NaN;
  const w = d - 360 * Math.floor((d + 180) / 360); // [-180, 180)
  return w === -180 ? 180 : w;
}

/** Remove the 360 deg jumps of a heading series (NaN kept, unwrapping continues after it). */
export function unwrapDeg(y: ReadonlyArray<number>): number[] {
  const out: number[] = [];
  let offset = 0;
  let prev = Number.NaN;
  for (const v of y) {
    if (!Number.isFinite(v)) { out.push(Number.NaN); continue; }
    if (Number.isFinite(prev)) {
      const d = v + offset - prev;
      offset -= 360 * Math.round(d / 360);
    }
    const u = v + offset;
    out.push(u);
    prev = u;
  }
  return out;
}

/** Wrap degrees to [-180, 180). */
export function wrapDeg(d: number): number {
  return ((((d + 180) % 360) + 360) % 360) - 180;
}

export interface ErrorStats {
  n: number;
  rms: number;
  p95: number;
  max: number;
}

/** RMS, 95th percentile (of |e|, linear interpolation) and max |e| over the finite values. */
export function errorStats(values: ReadonlyArray<number>): ErrorStats {
  const a = values.filter((v) => Number.isFinite(v)).map((v) => Math.abs(v));
  const n = a.length;
  if (n === 0) return { n: 0, rms: Number.NaN, p95: Number.NaN, max: Number.NaN };
  const rms = Math.sqrt(a.reduce((s, v) => s + v * v, 0) / n);
  a.sort((p, q) => p - q);
  const pos = 0.95 * (n - 1);
  const lo = Math.floor(pos);
  const hi = Math.min(lo + 1, n - 1);
  const p95 = (a[lo] as number) + ((a[hi] as number) - (a[lo] as number)) * (pos - lo);
  return { n, rms, p95, max: a[n - 1] as number };
}

/** A measured value with `digits` decimals; very small or huge ones in scientific notation. */
export function fmt(v: number | null | undefined, digits = 3): string {
  if (!isFiniteNum(v)) return '–';
  const abs = Math.abs(v);
  if (abs !== 0 && (abs < 1e-3 || abs >= 1e6)) return v.toExponential(2);
  return v.toFixed(digits);
}

/** A count: "415", "12,345" (never "415.000"). */
export function fmtCount(v: number | null | undefined): string {
  if (!isFiniteNum(v)) return '–';
  return Math.round(v).toLocaleString('en-US');
}

/** A signed difference: "+0.012", "−389" (count), "±0". */
export function fmtDelta(v: number, digits = 3, count = false): string {
  if (v === 0) return '±0';
  return (v > 0 ? '+' : '−') + (count ? fmtCount(Math.abs(v)) : fmt(Math.abs(v), digits));
}

/** Width in CSS pixels a plot in `el` gets (at least 300). */
export function plotWidth(el: Element | null | undefined): number {
  const w = el instanceof HTMLElement ? el.clientWidth : 0;
  const fallback = typeof window === 'undefined' ? 1000 : window.innerWidth;
  return Math.max(300, Math.round(w || fallback));
}

/**
 * max_points for a min/max-decimated request of `nFields` columns drawn `widthPx` wide: the
 * server makes max_points / (2 fields) buckets, so this gives every trace one min and one max
 * per pixel column. Capped (and at least 200).
 */
export function pointsFor(widthPx: number, nFields: number, cap = 20000): number {
  return Math.max(200, Math.min(cap, 2 * Math.max(1, nFields) * Math.round(widthPx)));
}
