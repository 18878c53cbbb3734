/**
 * Configure form (model, smoother, augmented settings), diagnostics shaping and plots.
 * Fixtures: tests/fixtures/config_defaults.json is fusion.config.default_config_dict() split as
 * GET /config/defaults returns it; metrics_augmented_rts.json is the metrics of an augmented + RTS
 * solution of the shared sample (4 s updates, one 30 s configured outage). Regenerate after a
 * change of the core (from the repository root):
 *   .venv/bin/python -c "import json; from fusion.config import default_config_dict as f,
 *     config_schema as cs; d = f(); h = d.pop('_help');
 *     print(json.dumps({'config': d, 'descriptions': h, 'keys': cs()}, indent=1))"
 *     > frontend/tests/fixtures/config_defaults.json
 *   metrics: fusion.pipeline solve(preprocess(load_recording(sample)), parse_config({"model":
 *     "augmented", "smoother": true, "update": {"every_s": 4}, "outages_gps_sow": [[a, a + 30]]}),
 *     load_truth(sample/truth.csv)).metrics dumped as JSON.
 */
import { readFileSync } from 'node:fs';
import { describe, expect, it } from 'vitest';
import type { ConfigDefaults, JsonObject, Metrics } from '../src/api/types';
import { buildConfig, merge, PRESETS, unitOf, valueText, type ConfigFormValues } from '../src/lib/configform';
import {
  chi2Bounds95, forwardVsSmoothed, fractionOutside, metricAt, outageRows, readDiagnostics, restFloorsText, sigmaHonestyRows, withheldRows,
} from '../src/lib/diagnostics';
import { metricsMatrix } from '../src/lib/metrics_table';
import { specToCsv } from '../src/plots/csv';
import { biasSpec, forwardMinusSmoothedSpec, nisSpec, whitenessSpec } from '../src/plots/diagnostics';
import { componentSpec, fusedLabel, sigmaSpec, trajectorySpec, type SolutionData } from '../src/plots/solution';

const fixture = (name: string) => JSON.parse(readFileSync(new URL(`./fixtures/${name}`, import.meta.url), 'utf8')) as unknown;
const DEFAULTS = fixture('config_defaults.json') as ConfigDefaults;
const METRICS = fixture('metrics_augmented_rts.json') as Metrics;

/** Form values as a card shows them for a configuration (every input holding its value's text). */
function formValues(cfg: JsonObject): ConfigFormValues {
  const upd = cfg.update as JsonObject;
  const text = (o: JsonObject) => Object.fromEntries(Object.entries(o).map(([k, v]) => [k, typeof v === 'boolean' ? v : valueText(v)]));
  const extra: Record<string, string | boolean> = {};
  for (const k of ['loop', 'velocity_method', 'use_reported_sd', 'interval_mean_inputs']) {
    const v = cfg[k];
    extra[k] = typeof v === 'boolean' ? v : String(v);
  }
  return {
    model: String(cfg.model), gps_solution: String(cfg.gps_solution),
    update_mode: 'every_s', every_s: String(upd.every_s), random_sigma_s: '4', seed: '1',
    observations: cfg.observations as string[], outages: '', smoother: cfg.smoother === true,
    extra, noise: text(cfg.noise as JsonObject) as Record<string, string>, augmented: text(cfg.augmented as JsonObject),
  };
}

describe('configuration building', () => {
  it('the paper LKF: no augmented block, numbers and booleans typed as in the defaults', () => {
    const { config, errors } = buildConfig(formValues(DEFAULTS.config), DEFAULTS.config);
    expect(errors).toEqual([]);
    expect(config.model).toBe('paper_lkf');
    expect(config.augmented).toBeUndefined();
    expect(config.smoother).toBe(false);
    expect(config.interval_mean_inputs).toBe(true);
    expect(config.noise).toEqual(DEFAULTS.config.noise);
    expect(config.update).toEqual({ every_s: 1 });
  });

  it('the augmented + RTS preset round-trips the augmented defaults exactly', () => {
    const preset = PRESETS.find((p) => p.name === 'augmented + RTS, 4 s')!;
    const initial = merge(DEFAULTS.config, preset.patch);
    const { config, errors } = buildConfig(formValues(initial), DEFAULTS.config);
    expect(errors).toEqual([]);
    expect(config.model).toBe('augmented');
    expect(config.smoother).toBe(true);
    expect(config.update).toEqual({ every_s: 4 });
    expect(config.augmented).toEqual(DEFAULTS.config.augmented);
    const aug = config.augmented as JsonObject;
    expect(aug.lever_arm_b_m).toEqual([0, 0]);
    expect(typeof aug.acc_bias_tau_s).toBe('number');
    expect(typeof aug.nhc).toBe('boolean');
  });

  it('unreadable inputs name the dotted key; ranges are left to the core; lever arm parsed from "x, y"', () => {
    const v = formValues(merge(DEFAULTS.config, { model: 'augmented' }));
    v.augmented.lever_arm_b_m = '0.5; -0.25';
    v.augmented.acc_bias_tau_s = 'abc';
    v.augmented.nhc_sigma_m_s = '-1';
    v.every_s = '5000';
    v.observations = [];
    const { config, errors } = buildConfig(v, DEFAULTS.config);
    expect((config.augmented as JsonObject).lever_arm_b_m).toEqual([0.5, -0.25]);
    expect(errors).toHaveLength(1);
    expect(errors[0]).toMatch(/^augmented\.acc_bias_tau_s: not a number/);
    // sent as typed: the core's parser refuses them with its own messages
    expect((config.augmented as JsonObject).nhc_sigma_m_s).toBe(-1);
    expect(config.update).toEqual({ every_s: 5000 });
    expect(config.observations).toEqual([]);
  });

  it('the choices, ranges and help of the inputs come from GET /config/defaults', () => {
    const key = (k: string) => DEFAULTS.keys.find((x) => x.key === k);
    expect(key('update.every_s')).toMatchObject({ minimum: 0, maximum: 3600, exclusive_minimum: true });
    expect(key('model')?.choices).toEqual(['paper_lkf', 'augmented']);
    expect(key('augmented.bias_model')?.choices).toEqual(['gauss_markov', 'random_walk']);
    expect(key('observations')?.choices).toEqual(['position', 'velocity', 'heading']);
    expect(key('augmented.nhc')?.description).toContain('non-holonomic');
    for (const [k] of Object.entries(DEFAULTS.config.augmented as JsonObject)) expect(key(`augmented.${k}`)?.description, k).toBeTruthy();
  });

  it('units from the key names', () => {
    expect(unitOf('acc_bias_sigma_m_s2')).toBe('m/s²');
    expect(unitOf('acc_noise_m_s2_sqrt_hz')).toBe('m/s²/√Hz');
    expect(unitOf('gyro_bias_sigma_rad_s')).toBe('rad/s');
    expect(unitOf('nhc_sigma_m_s')).toBe('m/s');
    expect(unitOf('gyro_bias_tau_s')).toBe('s');
    expect(unitOf('lever_arm_b_m')).toBe('m');
    expect(unitOf('acc_scale_sigma')).toBe('');
  });
});

describe('diagnostics shaping', () => {
  it('shows the withheld-epoch scores, smoothed first', () => {
    const m = { withheld: { forward: { n_epochs: 1800, rms_m: 0.3163, p95_m: 0.66, max_m: 2.65 }, fused: { n_epochs: 1800, rms_m: 0.0291, p95_m: 0.057, max_m: 0.17 } } } as unknown as Metrics;
    expect(withheldRows(m)).toEqual([
      ['withheld epochs, smoothed or filtered: RMS / 95 % / max', '0.029 / 0.057 / 0.170 m (1800 epochs)'],
      ['withheld epochs, forward filter: RMS / 95 % / max', '0.316 / 0.660 / 2.650 m (1800 epochs)'],
    ]);
    expect(withheldRows({ withheld: { fused: { n_epochs: 0, rms_m: null } } } as unknown as Metrics)[0]?.[1]).toBe('no epoch withheld (every fix was used)');
    expect(withheldRows({} as Metrics)).toEqual([]);
  });

  it('lists the settings raised to the rest-phase floors', () => {
    const m = { rest_floors: { floors: {}, basis: {}, raised: { acc_noise_m_s2_sqrt_hz: { given: 0.005, used: 0.01606 }, acc_bias_tau_s: { given: 300, used: 30 } } } } as unknown as Metrics;
    expect(restFloorsText(m)).toBe('acc_noise_m_s2_sqrt_hz 0.00500 → 0.0161, acc_bias_tau_s 300 → 30.0');
    expect(restFloorsText({ rest_floors: { raised: {} } } as unknown as Metrics)).toBe('none (the settings cover the sensor)');
    expect(restFloorsText({ model: 'paper_lkf' } as unknown as Metrics)).toBeNull();
  });

  it('reads NIS, whiteness and sigma honesty of a real augmented + RTS solution', () => {
    const d = readDiagnostics(METRICS)!;
    const raw = metricAt(METRICS, 'diagnostics.nis') as JsonObject;
    expect(d.nis!.mean_nis_over_dof).toBe(raw.mean_nis_over_dof);
    expect(d.nis!.n).toBe(raw.n);
    expect(d.whiteness.north!.autocorrelation).toHaveLength(5);
    expect(d.whiteness.east!.bound_95).toBeCloseTo(1.96 / Math.sqrt(d.whiteness.east!.n), 12);
    expect(d.sigma!.expected).toEqual([0.683, 0.954, 0.997]);
    const rows = sigmaHonestyRows(d.sigma!);
    expect(rows.map((r) => r.k)).toEqual([1, 2, 3]);
    expect(rows[1]!.observed).toBe(metricAt(METRICS, 'diagnostics.sigma_honesty.within_2_sigma'));
    expect(readDiagnostics({ horizontal_rms_m: 1 })).toBeNull();
  });

  it('sigma verdicts: fewer inside than expected = optimistic, more = pessimistic', () => {
    const rows = sigmaHonestyRows({ n: 100, within: [0.4, 0.99, 0.9], expected: [0.683, 0.954, 0.997], nees_position_mean: null });
    expect(rows.map((r) => r.verdict)).toEqual(['optimistic', 'ok', 'optimistic']);
    expect(sigmaHonestyRows({ n: 100, within: [0.9, 1, 1], expected: [0.683, 0.954, 0.997], nees_position_mean: null })[0]!.verdict).toBe('pessimistic');
  });

  it('chi-square 95 % bounds: table for small dof, Wilson-Hilferty within 1 % beyond', () => {
    expect(chi2Bounds95(2)[1]).toBeCloseTo(-2 * Math.log(0.025), 3); // chi2(2) is exponential
    expect(chi2Bounds95(2)[0]).toBeCloseTo(-2 * Math.log(0.975), 3);
    const [lo, hi] = chi2Bounds95(10); // scipy: 3.2470, 20.4832
    expect(Math.abs(lo / 3.247 - 1)).toBeLessThan(0.01);
    expect(Math.abs(hi / 20.4832 - 1)).toBeLessThan(0.01);
    expect(fractionOutside([0.001, 1, 8, Number.NaN], [2, 2, 2, 2])).toBeCloseTo(2 / 3, 12);
  });

  it('outage rows and forward vs smoothed', () => {
    const rows = outageRows(METRICS);
    expect(rows).toHaveLength(1);
    expect(rows[0]!.kind).toBe('configured');
    expect(rows[0]!.duration_s).toBeCloseTo(30, 9);
    expect(rows[0]!.ins_end_error_m!).toBeGreaterThan(rows[0]!.end_error_m!);
    expect(outageRows({ outages: [{ start_t_gps_s: 10, end_t_gps_s: 25, max_error_m: null, end_error_m: null }] })[0]!.duration_s).toBe(15);
    const fs = forwardVsSmoothed(METRICS);
    const rms = fs.find((r) => r.label === 'horizontal RMS')!;
    expect(rms.smoothed).toBe(METRICS.horizontal_rms_m);
    expect(rms.forward).toBe(metricAt(METRICS, 'forward.horizontal_rms_m'));
    expect(rms.smoothed!).toBeLessThan(rms.forward!);
    expect(forwardVsSmoothed({ ...METRICS, estimate: 'forward' })).toEqual([]);
  });

  it('compare matrix: nested diagnostics as percent, forward rows', () => {
    const m = metricsMatrix([{ id: 'a', metrics: METRICS }, { id: 'b', metrics: { horizontal_rms_m: 1 } }], 'b');
    const w2 = m.find((r) => r.key === 'diagnostics.sigma_honesty.within_2_sigma')!;
    expect(w2.cells[0]!.value).toBeCloseTo(100 * (metricAt(METRICS, 'diagnostics.sigma_honesty.within_2_sigma') as number), 9);
    expect(w2.cells[1]!.value).toBeNull();
    expect(m.find((r) => r.key === 'diagnostics.nis.mean_nis_over_dof')!.cells[0]!.value).toBe(metricAt(METRICS, 'diagnostics.nis.mean_nis_over_dof'));
    expect(m.some((r) => r.key === 'forward.horizontal_rms_m')).toBe(true);
  });
});

function smoothedRun(): SolutionData {
  const n = 50;
  const t = Array.from({ length: n }, (_, i) => 1000 + i);
  const north = t.map((_, i) => i);
  const fwd = north.map((v, i) => v + 0.1 * Math.sin(i));
  return {
    t0_gps_s: 1000, model: 'augmented',
    series: {
      t_gps_s: t, fused_north_m: north, fused_east_m: north, forward_north_m: fwd, forward_east_m: fwd,
      ins_north_m: north, ins_east_m: north, sd_north_m: t.map(() => 0.01), sd_east_m: t.map(() => 0.01),
      forward_sd_north_m: t.map(() => 0.02), forward_sd_east_m: t.map(() => 0.02),
      forward_minus_smoothed_m: fwd.map((v, i) => Math.abs(v - (north[i] as number)) * Math.SQRT2),
      est_b_ax_m_s2: t.map(() => 0.01), est_b_ay_m_s2: t.map(() => -0.002), est_b_gz_deg_s: t.map(() => 0.0005),
    },
    gps: null,
    innovations: { t_gps_s: [1004, 1008, 1012, 1016], nis: [0.01, 1.5, 9, 2], dof: [2, 2, 2, 3] },
  };
}

describe('diagnostic and forward plots', () => {
  const d = smoothedRun();
  const names = (s: { data: unknown[] }) => s.data.map((t) => (t as { name: string }).name);

  it('forward trace next to the smoothed one; forward sigmas dashed', () => {
    expect(fusedLabel(d)).toBe('smoothed (RTS)');
    expect(names(trajectorySpec(d, 'light'))).toEqual(expect.arrayContaining(['forward filter', 'smoothed (RTS)']));
    const c = componentSpec(d, 'north', 'light');
    expect((c.data.find((t) => (t as { name: string }).name === 'forward filter') as { y: number[] }).y).toBe(d.series.forward_north_m);
    expect(names(sigmaSpec(d, 'position', 'light'))).toEqual(['σ north', 'σ east', 'σ north (forward)', 'σ east (forward)']);
    const plain = { ...d, series: { ...d.series, forward_north_m: [], forward_east_m: [], forward_sd_north_m: [], forward_sd_east_m: [] }, model: 'paper_lkf' };
    expect(fusedLabel(plain)).toBe('fused (LKF)');
    expect(names(sigmaSpec(plain, 'position', 'light'))).toEqual(['σ north', 'σ east']);
  });

  it('NIS with chi-square bounds of each row dof, fraction outside in the title, log axis', () => {
    const s = nisSpec(d, 'light')!;
    const hi = s.data.find((t) => (t as { name: string }).name === 'χ² 97.5 %') as { y: number[] };
    expect(hi.y[0]).toBeCloseTo(7.3778, 3);
    expect(hi.y[3]).toBeCloseTo(9.3484, 3);
    expect((s.layout.title as { text: string }).text).toContain('50.0 % outside'); // 0.01 < 0.0506 and 9 > 7.38
    expect(s.layout.yaxis?.type).toBe('log');
    expect((s.layout.yaxis?.title as { text: string }).text).toMatch(/\(.+\)/);
  });

  it('whiteness stems + bound; CSV holds one row per lag and component, no helpers', () => {
    const w = readDiagnostics(METRICS)!.whiteness;
    const s = whitenessSpec(w, 'light')!;
    const csv = specToCsv(s).trim().split('\n');
    expect(csv[0]).toBe('trace,lag (updates),autocorrelation r_k (dimensionless)');
    expect(csv.filter((l) => l.startsWith('north')).length).toBe(5);
    expect(csv.filter((l) => l.startsWith('±95 % bound')).length).toBe(2);
    expect(csv.some((l) => l.startsWith('_'))).toBe(false);
    expect(whitenessSpec({ north: null, east: null }, 'light')).toBeNull();
  });

  it('bias and forward-minus-smoothed plots only when their columns exist, units on the axes', () => {
    const acc = biasSpec(d, 'acc', 'light')!;
    expect(names(acc)).toEqual(['b ax', 'b ay']);
    expect((acc.layout.yaxis?.title as { text: string }).text).toBe('bias (m/s²)');
    expect((biasSpec(d, 'gyro', 'light')!.layout.yaxis?.title as { text: string }).text).toBe('bias (deg/s)');
    expect((forwardMinusSmoothedSpec(d, 'light')!.layout.yaxis?.title as { text: string }).text).toBe('distance (m)');
    const bare = { ...d, series: { t_gps_s: d.series.t_gps_s ?? [] } };
    expect(biasSpec(bare, 'acc', 'light')).toBeNull();
    expect(forwardMinusSmoothedSpec(bare, 'light')).toBeNull();
  });
});
