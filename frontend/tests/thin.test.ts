import { describe, expect, it } from 'vitest';
import { thinIndices, thinLines } from '../src/plots/thin';

const range = (n: number) => Array.from({ length: n }, (_, i) => i);

describe('per-trace thinning of time-plot lines', () => {
  it('keeps every pixel column\'s minimum and maximum, the ends, and draws the same envelope', () => {
    const n = 10_000;
    const x = range(n).map((i) => i * 0.04);
    const y = x.map((t) => Math.sin(t) + 0.3 * Math.sin(37 * t));
    const idx = thinIndices(x, y, 100);
    expect(idx).not.toBeNull();
    const keep = Array.from(idx as Int32Array);
    expect(keep.length).toBeLessThanOrEqual(2 * 100 + 2);
    expect(keep[0]).toBe(0);
    expect(keep[keep.length - 1]).toBe(n - 1);
    expect(keep.every((v, i) => i === 0 || v > (keep[i - 1] as number))).toBe(true);
    // per pixel column: the kept points' min and max are the column's own
    const col = (t: number) => Math.min(99, Math.floor((t - (x[0] as number)) * 100 / ((x[n - 1] as number) - (x[0] as number))));
    for (let b = 0; b < 100; b++) {
      const all = range(n).filter((i) => col(x[i] as number) === b).map((i) => y[i] as number);
      const kept = keep.filter((i) => col(x[i] as number) === b).map((i) => y[i] as number);
      expect(Math.min(...kept)).toBe(Math.min(...all));
      expect(Math.max(...kept)).toBe(Math.max(...all));
    }
  });

  it('keeps a gap a gap (a NaN per column that has one)', () => {
    const x = range(3000);
    const y = x.map((i) => (i >= 1000 && i < 1100 ? Number.NaN : i % 7));
    const keep = Array.from(thinIndices(x, y, 100) as Int32Array);
    const nans = keep.filter((i) => Number.isNaN(y[i] as number));
    expect(nans.length).toBeGreaterThanOrEqual(3); // the gap spans 3-4 columns of 30 points
    expect(nans.every((i) => i >= 1000 && i < 1100)).toBe(true);
  });

  it('leaves short, unsorted and marker traces as they are', () => {
    expect(thinIndices(range(250), range(250), 100)).toBeNull();
    const unsorted = range(1000).reverse();
    expect(thinIndices(unsorted, range(1000), 100)).toBeNull();
    const line = { type: 'scatter', mode: 'lines', x: range(5000), y: range(5000).map((i) => i % 11) };
    const markers = { ...line, mode: 'markers' };
    const [a, b] = thinLines([line, markers], 200);
    expect((a as typeof line).x.length).toBeLessThanOrEqual(402);
    expect(b).toBe(markers);
    expect(line.x).toHaveLength(5000); // the spec itself is not changed (the CSV keeps all)
    // a WebGL line thinned below the WebGL threshold becomes an SVG one
    const [gl] = thinLines([{ ...line, type: 'scattergl' }], 200);
    expect((gl as typeof line).type).toBe('scatter');
  });
});
