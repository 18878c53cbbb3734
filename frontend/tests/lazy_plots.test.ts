import { describe, expect, it } from 'vitest';
import { LazyRunner } from '../src/lib/lazy';
import { glTrace, MARKER_MAX_POINTS, modeFor } from '../src/plots/traces';

describe('fewer SVG nodes', () => {
  it('draws marker traces over the limit as lines, short ones keep their markers', () => {
    expect(modeFor('markers', MARKER_MAX_POINTS)).toBe('markers');
    expect(modeFor('markers', MARKER_MAX_POINTS + 1)).toBe('lines');
    expect(modeFor('lines+markers', 5000)).toBe('lines');
    expect(modeFor('lines', 10)).toBe('lines');
    const xs = Array.from({ length: 2000 }, (_, i) => i);
    const t = glTrace('GPS', xs, xs, { color: '#000', mode: 'markers', size: 4 }) as { mode: string; marker?: unknown; line?: { width: number } };
    expect(t.mode).toBe('lines');
    expect(t.marker).toBeUndefined();
    expect(t.line?.width).toBe(1);
  });
});

describe('LazyRunner', () => {
  it('runs jobs one after the other, each in its own task; without an observer everything is near', async () => {
    const lazy = new LazyRunner();
    const order: string[] = [];
    const a = lazy.run(async () => { order.push('a0'); await Promise.resolve(); order.push('a1'); });
    const b = lazy.run(async () => { order.push('b'); });
    let seen = false;
    lazy.watch({} as Element, () => { seen = true; });
    expect(seen).toBe(true);
    await Promise.all([a, b]);
    expect(order).toEqual(['a0', 'a1', 'b']);
    lazy.close();
    let ran = false;
    await lazy.run(async () => { ran = true; });
    expect(ran).toBe(false);
  });
});
