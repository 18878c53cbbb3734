/**
 * Per-trace thinning of time-plot lines to the plot's pixel width, just before drawing.
 *
 * The server decimates a window once for all of a plot's columns (the rows of every column's
 * minimum and maximum per bucket), so with k columns each trace gets 2k points per pixel
 * column where 2 draw the same picture. Here every line trace keeps, per pixel column of its
 * own x extent, only the rows of its own minimum and maximum (and of its first NaN, so a gap
 * stays a gap), plus its first and last point: every pixel column spans the same range of
 * values as before (the segments between columns may join at other points), with about a k-th
 * of the points for plotly to lay out (and as SVG when that leaves fewer than
 * GL_MIN_POINTS of a WebGL trace). Markers are left alone (each is drawn).
 */

import { traceType } from './traces';

interface LineTrace { type?: string; mode?: string; x?: ArrayLike<number>; y?: ArrayLike<number> }

/** Indices (ascending) of the rows a line of `n` points keeps at `columns` pixel columns, or null to keep all. */
export function thinIndices(x: ArrayLike<number>, y: ArrayLike<number>, columns: number): Int32Array | null {
  const n = Math.min(x.length, y.length);
  const cols = Math.max(1, Math.floor(columns));
  if (n <= 2.5 * cols) return null; // about as many as it would keep
  const x0 = x[0] as number;
  const x1 = x[n - 1] as number;
  if (!(x1 > x0)) return null; // not an increasing time axis
  const lo = new Int32Array(cols).fill(-1);
  const hi = new Int32Array(cols).fill(-1);
  const gap = new Int32Array(cols).fill(-1);
  const scale = cols / (x1 - x0);
  let prev = -Infinity;
  for (let i = 0; i < n; i++) {
    const xi = x[i] as number;
    if (!(xi >= prev)) return null; // x not sorted: draw as is
    prev = xi;
    const b = Math.min(cols - 1, Math.floor((xi - x0) * scale));
    const v = y[i] as number;
    if (Number.isNaN(v)) { if (gap[b] === -1) gap[b] = i; continue; }
    if (lo[b] === -1 || v < (y[lo[b] as number] as number)) lo[b] = i;
    if (hi[b] === -1 || v > (y[hi[b] as number] as number)) hi[b] = i;
  }
  const out = new Int32Array(3 * cols + 2);
  let m = 0;
  let last = -1;
  const push = (i: number) => { if (i > last) { out[m++] = i; last = i; } };
  push(0);
  for (let b = 0; b < cols; b++) {
    const picks = [lo[b] as number, hi[b] as number, gap[b] as number].filter((i) => i >= 0).sort((p, q) => p - q);
    for (const i of picks) push(i);
  }
  push(n - 1);
  return out.subarray(0, m);
}

/** The traces to draw: line traces of more than 2.5 points per pixel column thinned (new objects), the others as they are. */
export function thinLines<T extends object>(data: ReadonlyArray<T>, widthPx: number): T[] {
  return data.map((t) => {
    const tr = t as LineTrace;
    if ((tr.type !== undefined && tr.type !== 'scatter' && tr.type !== 'scattergl') || tr.mode !== 'lines' || !tr.x || !tr.y) return t;
    const idx = thinIndices(tr.x, tr.y, widthPx);
    if (!idx) return t;
    const xs = tr.x;
    const ys = tr.y;
    // a WebGL trace thinned below GL_MIN_POINTS is drawn as SVG like any short trace
    const type = tr.type === 'scattergl' ? traceType(idx.length) : tr.type;
    return { ...t, ...(type !== undefined ? { type } : {}), x: Array.from(idx, (i) => xs[i] as number), y: Array.from(idx, (i) => ys[i] as number) };
  });
}
