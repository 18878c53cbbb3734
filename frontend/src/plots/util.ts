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

export function fmt(v: number | null | undefined, digits = 3): string {
  if (!isFiniteNum(v)) return '–';
  const abs = Math.abs(v);
  if (abs !== 0 && (abs < 1e-3 || abs >= 1e6)) return v.toExponential(2);
  return v.toFixed(digits);
}
