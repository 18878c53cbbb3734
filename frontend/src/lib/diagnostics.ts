/**
 * Filter diagnostics of a solution's metrics (fusion/evaluation/metrics.py): NIS against chi-square,
 * whiteness of the normalised innovations, sigma honesty, outages, forward vs smoothed.
 * Pure: metrics JSON in, typed rows out; missing or malformed parts become null.
 */
import type { Json, Metrics } from '../api/types';

export interface NisDiag {
  n: number;
  mean_nis: number | null;
  mean_dof: number | null;
  mean_nis_over_dof: number | null;
  fraction_outside_95: number | null;
  expected_fraction_outside: number;
}

export interface WhitenessDiag {
  n: number;
  autocorrelation: number[];
  bound_95: number;
  white: boolean | null;
}

export interface SigmaHonestyDiag {
  n: number;
  within: [number | null, number | null, number | null];
  expected: [number, number, number];
  nees_position_mean: number | null;
}

export interface Diagnostics {
  nis: NisDiag | null;
  whiteness: { north: WhitenessDiag | null; east: WhitenessDiag | null };
  sigma: SigmaHonestyDiag | null;
}

type Obj = { [k: string]: Json | undefined };

function obj(v: Json | undefined): Obj | null {
  return v && typeof v === 'object' && !Array.isArray(v) ? (v as Obj) : null;
}

function num(v: Json | undefined): number | null {
  return typeof v === 'number' && Number.isFinite(v) ? v : null;
}

/** Value at a dotted path of a metrics object (e.g. "diagnostics.nis.mean_nis_over_dof"). */
/**
 * The augmented settings the solver raised to the floors from the recording's rest phase
 * (metrics.rest_floors.raised, fusion/nav/models/rest_floors.py), as "key given → used" text;
 * null when the solution has no such block (paper LKF, or the floors turned off).
 */
export function restFloorsText(m: Metrics | null | undefined): string | null {
  const raised = obj(metricAt(m, 'rest_floors.raised'));
  if (!raised) return null;
  const items = Object.entries(raised).map(([k, v]) => {
    const o = obj(v) ?? {};
    const num = (x: Json | undefined) => (typeof x === 'number' ? x.toPrecision(3) : '–');
    return `${k} ${num(o.given)} → ${num(o.used)}`;
  });
  return items.length ? items.join(', ') : 'none (the settings cover the sensor)';
}

/**
 * Errors at the carrier-phase epochs the filter did not use (metrics.withheld, fusion/evaluation/withheld.py):
 * the honest score without truth. One row per estimate (smoothed first), or none.
 */
export function withheldRows(m: Metrics | null | undefined): [string, string][] {
  const w = obj(metricAt(m, 'withheld'));
  if (!w) return [];
  const out: [string, string][] = [];
  const f = (x: Json | undefined) => (typeof x === 'number' ? x.toFixed(3) : '–');
  for (const [key, label] of [['fused', 'smoothed or filtered'], ['forward', 'forward filter']] as const) {
    const r = obj(w[key]);
    if (!r) continue;
    const n = typeof r.n_epochs === 'number' ? r.n_epochs : 0;
    const text = n > 0 ? `${f(r.rms_m)} / ${f(r.p95_m)} / ${f(r.max_m)} m (${n} epochs)` : 'no epoch withheld (every fix was used)';
    out.push([`withheld epochs, ${label}: RMS / 95 % / max`, text]);
  }
  return out;
}

export function metricAt(m: Metrics | null | undefined, path: string): Json | undefined {
  let cur: Json | undefined = m as Json | undefined;
  for (const part of path.split('.')) {
    const o = obj(cur);
    if (!o) return undefined;
    cur = o[part];
  }
  return cur;
}

function whitenessOf(v: Json | undefined): WhitenessDiag | null {
  const o = obj(v);
  if (!o || !Array.isArray(o.autocorrelation)) return null;
  const r = o.autocorrelation.map((x) => (typeof x === 'number' ? x : Number.NaN));
  const bound = num(o.bound_95);
  if (bound === null || r.length === 0) return null;
  return { n: num(o.n) ?? 0, autocorrelation: r, bound_95: bound, white: typeof o.white === 'boolean' ? o.white : null };
}

/** The diagnostics block of a solution's metrics; null parts where the filter had too few updates. */
export function readDiagnostics(m: Metrics | null | undefined): Diagnostics | null {
  const d = obj(metricAt(m, 'diagnostics'));
  if (!d) return null;
  const n = obj(d.nis);
  const nis: NisDiag | null = n && num(n.n) ? {
    n: num(n.n) ?? 0,
    mean_nis: num(n.mean_nis),
    mean_dof: num(n.mean_dof),
    mean_nis_over_dof: num(n.mean_nis_over_dof),
    fraction_outside_95: num(n.fraction_outside_95),
    expected_fraction_outside: num(n.expected_fraction_outside) ?? 0.05,
  } : null;
  const s = obj(d.sigma_honesty);
  const exp = Array.isArray(s?.expected) ? s.expected.map((x) => num(x)) : [];
  const sigma: SigmaHonestyDiag | null = s && num(s.n) ? {
    n: num(s.n) ?? 0,
    within: [num(s.within_1_sigma), num(s.within_2_sigma), num(s.within_3_sigma)],
    expected: [exp[0] ?? 0.683, exp[1] ?? 0.954, exp[2] ?? 0.997],
    nees_position_mean: num(s.nees_position_mean),
  } : null;
  return { nis, whiteness: { north: whitenessOf(d.whiteness_north), east: whitenessOf(d.whiteness_east) }, sigma };
}

export interface SigmaRow { k: 1 | 2 | 3; observed: number | null; expected: number; verdict: 'ok' | 'optimistic' | 'pessimistic' | null }

/**
 * 1/2/3 sigma rows: the fraction of errors inside k of the filter's own sigma vs the Gaussian
 * expectation. Fewer inside than expected (by more than `tol`) = the filter is optimistic
 * (sigma too small); more = pessimistic.
 */
export function sigmaHonestyRows(s: SigmaHonestyDiag, tol = 0.05): SigmaRow[] {
  return ([1, 2, 3] as const).map((k, i) => {
    const observed = s.within[i] ?? null;
    const expected = s.expected[i] ?? 0;
    // at 3 sigma the expectation 99.7 % leaves no room above: only "optimistic" can be told
    const verdict = observed === null ? null
      : observed < expected - tol ? 'optimistic'
        : k < 3 && observed > expected + tol ? 'pessimistic' : 'ok';
    return { k, observed, expected, verdict };
  });
}

/** Chi-square quantile (Wilson-Hilferty; exact table for 1..5 degrees of freedom at 2.5/97.5 %). */
const CHI2_TABLE: Record<number, [number, number]> = {
  1: [0.000982, 5.0239], 2: [0.05064, 7.3778], 3: [0.2158, 9.3484], 4: [0.4844, 11.1433], 5: [0.8312, 12.8325],
};

export function chi2Bounds95(dof: number): [number, number] {
  if (!(dof > 0)) return [Number.NaN, Number.NaN];
  const t = CHI2_TABLE[dof];
  if (t) return t;
  const z = 1.959964;
  const a = 2 / (9 * dof);
  const q = (zz: number) => dof * (1 - a + zz * Math.sqrt(a)) ** 3;
  return [q(-z), q(z)];
}

/** Fraction of finite NIS values outside their chi-square(dof) 95 % interval. */
export function fractionOutside(nis: ReadonlyArray<number>, dof: ReadonlyArray<number>): number {
  let n = 0;
  let out = 0;
  for (let i = 0; i < nis.length; i++) {
    const v = nis[i] as number;
    const d = dof[i] as number;
    if (!Number.isFinite(v) || !(d > 0)) continue;
    const [lo, hi] = chi2Bounds95(d);
    n++;
    if (v < lo || v > hi) out++;
  }
  return n ? out / n : Number.NaN;
}

export interface OutageRow {
  kind: string;
  start_t_gps_s: number | null;
  duration_s: number | null;
  max_error_m: number | null;
  end_error_m: number | null;
  ins_end_error_m: number | null;
}

/** metrics.outages -> rows (configured GPS masks and the aiding solution's own gaps). */
export function outageRows(m: Metrics | null | undefined): OutageRow[] {
  const outs = metricAt(m, 'outages');
  if (!Array.isArray(outs)) return [];
  return outs.map((o) => obj(o)).filter((o): o is Obj => o !== null).map((o) => {
    const a = num(o.start_t_gps_s);
    const b = num(o.end_t_gps_s);
    return {
      kind: typeof o.kind === 'string' ? o.kind : 'configured',
      start_t_gps_s: a,
      duration_s: num(o.duration_s) ?? (a !== null && b !== null ? b - a : null),
      max_error_m: num(o.max_error_m),
      end_error_m: num(o.end_error_m),
      ins_end_error_m: num(o.ins_end_error_m),
    };
  });
}

export interface ForwardVsSmoothedRow { label: string; unit: string; forward: number | null; smoothed: number | null }

/** The forward filter's metrics next to the smoothed ones (only when the solution was smoothed). */
export function forwardVsSmoothed(m: Metrics | null | undefined): ForwardVsSmoothedRow[] {
  if (metricAt(m, 'estimate') !== 'smoothed' || !obj(metricAt(m, 'forward'))) return [];
  const keys: [string, string, string][] = [
    ['horizontal_rms_m', 'horizontal RMS', 'm'], ['horizontal_p95_m', 'horizontal 95 %', 'm'],
    ['horizontal_max_m', 'horizontal max', 'm'], ['heading_rms_deg', 'heading RMS', 'deg'],
    ['velocity_rms_m_s', 'velocity RMS', 'm/s'],
  ];
  return keys.map(([k, label, unit]) => ({
    label, unit, forward: num(metricAt(m, `forward.${k}`)), smoothed: num(metricAt(m, k)),
  })).filter((r) => r.forward !== null || r.smoothed !== null);
}
