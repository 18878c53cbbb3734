import { describe, expect, it } from 'vitest';
import { configDiff, formatValue, withDefaults } from '../src/lib/diff';
import { deltaClass, humanKey, metricsMatrix } from '../src/lib/metrics_table';
import { gpsQualityRows } from '../src/lib/report';
import { compareColumnSpec, type CompareEntry } from '../src/plots/compare';
import { channelsSpec } from '../src/plots/recording';
import { gpsHeadingLabel } from '../src/plots/solution';
import { fmtCount, fmtDelta, pointsFor, unwrapDeg, wrapDiffDeg } from '../src/plots/util';

describe('a comparison that tells the truth', () => {
  it('wraps heading differences to (-180, 180]', () => {
    expect(wrapDiffDeg(312)).toBeCloseTo(-48, 12);
    expect(wrapDiffDeg(-181)).toBeCloseTo(179, 12);
    expect(wrapDiffDeg(180)).toBe(180);
    expect(wrapDiffDeg(-180)).toBe(180);
    expect(wrapDiffDeg(540)).toBe(180);
    expect(wrapDiffDeg(0.5)).toBe(0.5);
    expect(unwrapDeg([350, 355, 2, 8, Number.NaN, 15])).toEqual([350, 355, 362, 368, Number.NaN, 375]);
  });

  it('relative heading plot: no 360 deg spikes where the headings wrap', () => {
    const t = Array.from({ length: 21 }, (_, i) => 100 + i);
    const a = t.map((_, i) => (350 + 2 * i) % 360); // crosses north at i = 5
    const b = t.map((_, i) => (350 + 2 * i + 1.5) % 360); // 1.5 deg ahead, wraps one sample earlier
    const es: CompareEntry[] = [
      { id: 'a', label: 'a', color: '#000', series: { t_gps_s: t, fused_heading_deg: a } },
      { id: 'b', label: 'b', color: '#111', series: { t_gps_s: t.map((x) => x + 0.25), fused_heading_deg: b } },
    ];
    const rel = compareColumnSpec(es, 'fused_heading_deg', { title: 'ψ', unit: 'deg', name: 'h', t0_gps_s: 100, baselineId: 'a', angular: true }, 'light')!;
    const y = (rel.data[0] as { y: number[] }).y.filter((v) => Number.isFinite(v));
    expect(y.length).toBe(20);
    for (const v of y) expect(v).toBeCloseTo(1, 9); // 1.5 deg ahead, 0.25 s later at 2 deg/s
  });

  it('colours NIS/dof and sigma coverage by closeness to their expected values', () => {
    const nis = { lowerIsBetter: false, target: 1 };
    expect(deltaClass(nis, 1.174, 6.7e-6)).toBe('better');
    expect(deltaClass(nis, 6.7e-6, 1.174)).toBe('worse');
    const within2 = { lowerIsBetter: false, target: 95.45 };
    expect(deltaClass(within2, 96, 100)).toBe('better');
    expect(deltaClass({ lowerIsBetter: true }, 0.2, 0.3)).toBe('better');
    expect(deltaClass({ lowerIsBetter: false }, 519, 130)).toBe('');
    const m = metricsMatrix([
      { id: 'a', metrics: { diagnostics: { nis: { mean_nis_over_dof: 6.7e-6 } }, n_scored: 400, filter_start_t_gps_s: 5.79e8 } },
      { id: 'b', metrics: { diagnostics: { nis: { mean_nis_over_dof: 1.174 } }, n_scored: 415 } },
    ] as never, 'a');
    const row = m.find((r) => r.key === 'diagnostics.nis.mean_nis_over_dof')!;
    expect(row.target).toBe(1);
    expect(m.find((r) => r.key === 'n_scored')!.label).toBe('samples scored (while driving)');
    expect(m.some((r) => r.key === 'filter_start_t_gps_s')).toBe(false);
  });

  it('human labels and numbers', () => {
    expect(humanKey('max_gap_s')).toEqual({ label: 'max gap', unit: 's', count: false });
    expect(humanKey('n_rest_samples').label).toBe('number of rest samples');
    expect(fmtCount(415)).toBe('415');
    expect(fmtCount(12345)).toBe('12,345');
    expect(fmtDelta(-389, 3, true)).toBe('−389');
    expect(fmtDelta(0.0125)).toBe('+0.013');
    expect(formatValue(true)).toBe('yes');
    expect(formatValue(0.1 + 0.2)).toBe('0.3');
    expect(pointsFor(800, 3)).toBe(4800);
    expect(pointsFor(800, 30)).toBe(20000);
  });

  it('differences only: defaults that equal each other are not differences', () => {
    const defaults = { model: 'paper_lkf', update: { every_s: 1 }, smoother: false, augmented: { nhc: true, acc_bias_tau_s: 300 } };
    const lkf = { model: 'paper_lkf', update: { every_s: 1 }, smoother: false };
    const aug = { model: 'augmented', update: { every_s: 4 }, smoother: true, augmented: { nhc: true, acc_bias_tau_s: 300 } };
    const diff = configDiff([lkf, aug], defaults).filter((r) => r.differs).map((r) => r.key);
    expect(diff).toEqual(['model', 'smoother', 'update.every_s']);
    // without the defaults the absent block counted as 2 differences
    expect(configDiff([lkf, aug]).filter((r) => r.differs).length).toBe(5);
    // a schedule is one of several shapes: never completed from the defaults
    const rnd = withDefaults({ update: { random_sigma_s: 4, seed: 1 } }, defaults) as { update: object };
    expect(rnd.update).toEqual({ random_sigma_s: 4, seed: 1 });
  });

  it('IMU logs: no empty plots, single-antenna wording, GPS rows with units', () => {
    expect(channelsSpec({ t_gps_s: [1, 2], a_V: [Number.NaN, Number.NaN] }, ['a_V'], 't', 'y', 'V', 'n', 0, 'light')).toBeNull();
    expect(gpsHeadingLabel({ t_gps_s: [1], ant2_east_m: [Number.NaN] })).toBe('GPS course (single antenna)');
    expect(gpsHeadingLabel({ t_gps_s: [1], ant2_east_m: [0.5] })).toBe('GPS baseline');
    const rows = new Map(gpsQualityRows({ epochs: 415, nominal_interval_s: 0.25, start_t_gps_s: 1010, end_t_gps_s: 1113.75, n_fixed: 400, n_float: 15, n_other: 0, outages: [], two_antennas: false }, 1000));
    expect(rows.get('epochs')).toBe('415 every 0.25 s');
    expect(rows.get('span (t − t₀)')).toBe('10.0 … 113.8 s');
    expect(rows.get('fixed / float / other epochs')).toBe('400 (96.4 %) / 15 (3.6 %) / 0 (0.0 %)');
    expect(rows.get('heading')).toContain('single antenna');
  });
});

describe('parallel coordinates of any chosen solutions', () => {
  it('one axis per differing setting and per metric', async () => {
    const { solutionsAsSweep } = await import('../src/lib/metrics_table');
    const { parcoordsDimensions } = await import('../src/lib/sweep');
    const sols = [
      { id: 'a', metrics: { horizontal_rms_m: 0.1, diagnostics: { nis: { mean_nis_over_dof: 1.2 } } } },
      { id: 'b', metrics: { horizontal_rms_m: 0.3, diagnostics: { nis: { mean_nis_over_dof: 0.8 } } } },
      { id: 'c', metrics: { horizontal_rms_m: 0.2 } },
    ];
    const diff = configDiff([{ model: 'paper_lkf', update: { every_s: 1 } }, { model: 'augmented', update: { every_s: 4 } }, { model: 'augmented', update: { every_s: 1 } }]);
    const doc = solutionsAsSweep(sols as never, diff);
    expect(doc.params).toEqual(['model', 'update.every_s']);
    const { dims } = parcoordsDimensions(doc, doc.metrics);
    expect(dims.map((d) => d.label)).toEqual(['model', 'update.every_s', 'horizontal_rms_m', 'nis_mean_over_dof']);
    expect(dims[0]!.ticktext).toEqual(['"augmented"', '"paper_lkf"']);
    expect(dims[3]!.values[2]).toBeNaN();
  });
});
