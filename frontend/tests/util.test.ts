import { describe, expect, it } from 'vitest';
import { bisectRight, errorStats, gapAtWraps, interpAt, wrapDeg } from '../src/plots/util';
import { perFileProgress } from '../src/lib/upload_progress';

describe('numeric helpers', () => {
  it('interpolates linearly and is NaN outside', () => {
    const xs = [0, 1, 3];
    const ys = [0, 10, 30];
    expect(interpAt(xs, ys, 0.5)).toBeCloseTo(5, 12);
    expect(interpAt(xs, ys, 2)).toBeCloseTo(20, 12);
    expect(interpAt(xs, ys, 3)).toBe(30);
    expect(interpAt(xs, ys, -0.1)).toBeNaN();
    expect(interpAt(xs, ys, 3.1)).toBeNaN();
    expect(bisectRight(xs, 1)).toBe(1);
    expect(bisectRight(xs, -1)).toBe(-1);
  });

  it('error stats: RMS, 95th percentile, max of |e| over finite values', () => {
    const e = Array.from({ length: 101 }, (_, i) => (i % 2 ? -i : i)); // |e| = 0..100
    const s = errorStats([...e, Number.NaN]);
    expect(s.n).toBe(101);
    expect(s.max).toBe(100);
    expect(s.p95).toBeCloseTo(95, 12);
    const rms = Math.sqrt(e.reduce((a, v) => a + v * v, 0) / 101);
    expect(s.rms).toBeCloseTo(rms, 12);
    expect(errorStats([Number.NaN]).n).toBe(0);
  });

  it('breaks heading lines at the 0/360 wrap only', () => {
    const r = gapAtWraps([0, 1, 2, 3], [350, 359, 2, 10]);
    expect(r.y.length).toBe(5);
    expect(r.y[2]).toBeNaN();
    expect(r.x[2]).toBeCloseTo(1.5, 12);
    expect(gapAtWraps([0, 1], [10, 20]).y).toEqual([10, 20]);
    expect(wrapDeg(190)).toBe(-170);
    expect(wrapDeg(-180)).toBe(-180);
  });

  it('splits upload progress over the files in FormData order', () => {
    // 3 files of 100, 300, 600 bytes; body has 100 bytes of multipart overhead (total 1100)
    const p = perFileProgress([100, 300, 600], 550, 1100); // half the body -> 500 of 1000 file bytes
    expect(p[0]).toBe(1);
    expect(p[1]).toBe(1);
    expect(p[2]).toBeCloseTo(100 / 600, 12);
    expect(perFileProgress([100, 300], 0, 500)).toEqual([0, 0]);
    expect(perFileProgress([100, 300], 500, 500)).toEqual([1, 1]);
  });
});

import { GL_MIN_POINTS, glTrace, traceType } from '../src/plots/traces';

describe('trace type', () => {
  it('uses WebGL only for big traces (browsers cap WebGL contexts per page)', () => {
    expect(traceType(GL_MIN_POINTS - 1)).toBe('scatter');
    expect(traceType(GL_MIN_POINTS)).toBe('scattergl');
    const small = glTrace('a', [0, 1], [1, 2], { color: '#000' }) as { type: string };
    expect(small.type).toBe('scatter');
  });
});

import { fmtDuration } from '../src/ui/dom';

describe('durations', () => {
  it('rounds to whole seconds before splitting minutes', () => {
    expect(fmtDuration(479.7)).toBe('8 min 00 s');
    expect(fmtDuration(717.73)).toBe('11 min 58 s');
    expect(fmtDuration(59.4)).toBe('0 min 59 s');
    expect(fmtDuration(null)).toBe('–');
  });
});
