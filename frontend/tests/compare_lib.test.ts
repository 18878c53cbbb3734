import { describe, expect, it } from 'vitest';
import { configDiff, flatten } from '../src/lib/diff';
import { metricsMatrix } from '../src/lib/metrics_table';
import { assignColors, PALETTE } from '../src/plots/colors';
import { compareColumnSpec, distanceToBaselineSpec, type CompareEntry } from '../src/plots/compare';
import { href, idsParam, parseHash } from '../src/router';
import { merge, parseOutages } from '../src/lib/configform';
import { countQ, ppsInWindow } from '../src/plots/recording';

describe('compare helpers', () => {
  it('colours are stable per id and independent of order, no clashes', () => {
    const ids = ['a1', 'b2', 'c3', 'd4'];
    const c1 = assignColors(ids);
    const c2 = assignColors([...ids].reverse());
    for (const id of ids) expect(c1.get(id)).toBe(c2.get(id));
    expect(new Set(c1.values()).size).toBe(4);
    const many = assignColors(Array.from({ length: PALETTE.length }, (_, i) => `id${i}`));
    expect(new Set(many.values()).size).toBe(PALETTE.length);
  });

  it('config differences: dotted keys, differs flag', () => {
    const a = { gps_solution: 'carrier_phase', update: { every_s: 1 }, noise: { r_position_m: 0.01 } };
    const b = { gps_solution: 'carrier_phase', update: { every_s: 4 }, noise: { r_position_m: 0.01 } };
    expect(flatten(a)).toEqual({ gps_solution: 'carrier_phase', 'update.every_s': 1, 'noise.r_position_m': 0.01 });
    const rows = configDiff([a, b]);
    expect(rows.filter((r) => r.differs).map((r) => r.key)).toEqual(['update.every_s']);
    const c = { ...a, update: { random_sigma_s: 4, seed: 1 } };
    const diff = configDiff([a, c]).filter((r) => r.differs).map((r) => r.key);
    expect(diff).toEqual(['update.every_s', 'update.random_sigma_s', 'update.seed']);
  });

  it('metrics matrix with deltas to the baseline', () => {
    const m = metricsMatrix([
      { id: 'a', metrics: { horizontal_rms_m: 0.4, n_updates: 400 } },
      { id: 'b', metrics: { horizontal_rms_m: 1.0, n_updates: 100, custom_x: 3 } },
    ], 'a');
    const rms = m.find((r) => r.key === 'horizontal_rms_m')!;
    expect(rms.cells[1]!.delta).toBeCloseTo(0.6, 12);
    expect(rms.cells[0]!.delta).toBe(0);
    expect(m.some((r) => r.key === 'heading_rms_deg')).toBe(false);
    expect(m.find((r) => r.key === 'custom_x')!.cells[0]!.value).toBeNull();
  });

  it('compares the withheld-epoch errors of solutions without truth', () => {
    const m = metricsMatrix([
      { id: 'a', metrics: { withheld: { fused: { rms_m: 0.029, max_m: 0.17 }, forward: { rms_m: 0.316 } } } },
      { id: 'b', metrics: { withheld: { fused: { rms_m: 0.073, max_m: 0.33 }, forward: { rms_m: 1.553 } } } },
    ] as never, 'a');
    const fwd = m.find((r) => r.key === 'withheld.forward.rms_m')!;
    expect(fwd.label).toContain('forward');
    expect(fwd.cells[1]!.delta).toBeCloseTo(1.237, 12);
    expect(m.find((r) => r.key === 'withheld.fused.rms_m')!.cells[0]!.value).toBe(0.029);
  });

  const entry = (id: string, off: number, dt = 0): CompareEntry => {
    const t = Array.from({ length: 11 }, (_, i) => 100 + i + dt);
    return { id, label: id, color: '#000', series: { t_gps_s: t, err_horizontal_m: t.map((x) => x - 100 + off), fused_north_m: t.map(() => off), fused_east_m: t.map(() => 0) } };
  };

  it('relative plots subtract the baseline interpolated at each time', () => {
    const es = [entry('a', 0), entry('b', 3, 0.5)];
    const abs = compareColumnSpec(es, 'err_horizontal_m', { title: 'e', unit: 'm', name: 'e', t0_gps_s: 100 }, 'light')!;
    expect(abs.data.length).toBe(2);
    const rel = compareColumnSpec(es, 'err_horizontal_m', { title: 'e', unit: 'm', name: 'e', t0_gps_s: 100, baselineId: 'a' }, 'light')!;
    expect(rel.data.length).toBe(1);
    const y = (rel.data[0] as { y: number[] }).y;
    expect(y[0]).toBeCloseTo(3, 12); // b at 100.5: 3.5; a at 100.5: 0.5
    expect(y[10]).toBeNaN(); // 110.5 is outside a's time span
    const dist = distanceToBaselineSpec(es, 'a', 100, 'light')!;
    expect((dist.data[0] as { y: number[] }).y[3]).toBeCloseTo(3, 12);
  });

  it('routes reproduce views', () => {
    const r = parseHash('#/compare?ids=ab12,cd34,ab12&baseline=cd34');
    expect(r.name).toBe('compare');
    expect(idsParam(r.query)).toEqual(['ab12', 'cd34']);
    expect(r.query.get('baseline')).toBe('cd34');
    expect(parseHash('#/solutions/9f0c').id).toBe('9f0c');
    expect(parseHash('#/solutions/').name).toBe('notfound');
    expect(parseHash('').name).toBe('list');
    expect(href('/compare', { ids: ['a', 'b'], baseline: 'a', rel: undefined })).toBe('#/compare?ids=a,b&baseline=a');
  });
});

describe('configure helpers', () => {
  it('merges presets into defaults and parses outages', () => {
    const m = merge({ update: { every_s: 1 }, noise: { a: 1, b: 2 } }, { update: { random_sigma_s: 4, seed: 1 }, noise: { b: 3 } });
    expect(m).toEqual({ update: { random_sigma_s: 4, seed: 1 }, noise: { a: 1, b: 3 } });
    expect(parseOutages('100 - 130\n\n200,260').outages).toEqual([[100, 130], [200, 260]]);
    expect(parseOutages('5 to x').errors[0]).toContain('line 1');
    expect(parseOutages('5 - 1')).toEqual({ outages: [[5, 1]], errors: [] }); // the core judges the order
  });

  it('PPS marks at integer seconds inside the window; Q counts', () => {
    expect(ppsInWindow(100, 110, 104.5, 107.2)).toEqual([105, 106, 107]);
    expect(ppsInWindow(100, 10000, 0, 5000)).toEqual([]); // too many to draw
    expect([...countQ([1, 1, 2, Number.NaN, 4]).entries()]).toEqual([[1, 2], [2, 1], [4, 1]]);
  });
});
