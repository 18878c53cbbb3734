/** Pure helpers of the configure form: presets and update-schedule naming. */
import type { Json, JsonObject } from '../api/types';

export type UpdateMode = 'every_s' | 'random_sigma_s' | 'all_epochs';

export interface ConfigPreset {
  name: string;
  patch: JsonObject;
}

/** The paper's configurations (section V): carrier phase every 1 s / 4 s / random sigma 4 s, pseudorange. */
export const PRESETS: ConfigPreset[] = [
  { name: 'cp 1 s', patch: { gps_solution: 'carrier_phase', update: { every_s: 1 } } },
  { name: 'cp 4 s', patch: { gps_solution: 'carrier_phase', update: { every_s: 4 } } },
  { name: 'cp random σ 4 s', patch: { gps_solution: 'carrier_phase', update: { random_sigma_s: 4, seed: 1 } } },
  { name: 'pr 1 s', patch: { gps_solution: 'pseudorange', update: { every_s: 1 } } },
  // the paper's conclusion: bias states, NHC/ZUPT, lever arm; RTS smoothing after the forward pass
  { name: 'augmented + RTS, 4 s', patch: { model: 'augmented', smoother: true, gps_solution: 'carrier_phase', update: { every_s: 4 } } },
  { name: 'augmented, pr 1 s', patch: { model: 'augmented', smoother: false, gps_solution: 'pseudorange', update: { every_s: 1 } } },
];

export const MODELS: { value: string; label: string }[] = [
  { value: 'paper_lkf', label: "paper's 5-state LKF" },
  { value: 'augmented', label: 'augmented (biases, NHC, ZUPT)' },
];

/**
 * Help for the augmented model's settings (fusion/nav/models/settings.py; /config/defaults gives the
 * values but describes "augmented" only as a whole).
 */
export const AUGMENTED_HELP: Record<string, string> = {
  formulation: 'ekf: closed loop, relinearised about the corrected estimate each step; lkf: open loop about the free INS (the paper)',
  bias_model: 'in-run biases as first-order Gauss-Markov processes or random walks',
  acc_bias_sigma_m_s2: 'accelerometer bias: steady-state sigma (GM) / sigma reached after tau (RW)',
  acc_bias_tau_s: 'accelerometer bias correlation time',
  gyro_bias_sigma_rad_s: 'gyro z bias: steady-state sigma (GM) / sigma after tau (RW)',
  gyro_bias_tau_s: 'gyro z bias correlation time',
  scale_factors: 'add scale-factor error states of gyro z and acc x (random constants)',
  acc_scale_sigma: 'initial sigma of the acc x scale factor (dimensionless)',
  gyro_scale_sigma: 'initial sigma of the gyro z scale factor (dimensionless)',
  acc_noise_m_s2_sqrt_hz: 'accelerometer white noise (velocity random walk)',
  gyro_noise_rad_s_sqrt_hz: 'gyro white noise (angle random walk)',
  pos_noise_m_sqrt_hz: 'small process-noise floor on position',
  nhc: 'non-holonomic constraint: zero lateral body velocity while moving',
  nhc_sigma_m_s: 'sigma of the NHC pseudo-measurement',
  nhc_every_s: 'interval of NHC updates',
  nhc_min_speed_m_s: 'NHC only above this speed',
  zupt: 'zero-velocity (and zero yaw-rate) updates while standing',
  zupt_sigma_m_s: 'sigma of the ZUPT pseudo-measurement',
  zupt_yaw_rate: 'also a zero yaw-rate update at standstill',
  zupt_every_s: 'interval of ZUPT updates',
  zupt_window_s: 'window of the standstill test (variance / mean of gyro z and acc x/y)',
  zupt_acc_std_m_s2: 'standstill: max std of acc x/y in the window',
  zupt_gyro_std_rad_s: 'standstill: max std of gyro z in the window',
  zupt_acc_mean_m_s2: 'standstill: max |mean| of acc x/y in the window',
  zupt_gyro_mean_rad_s: 'standstill: max |mean| of gyro z in the window',
  zupt_max_speed_m_s: "standstill: the filter's own speed must be below this",
  noise_floor_from_rest: "raise the noise, ZUPT thresholds (and, after gyro-attitude levelling, the acc bias) to what the recording's rest phase shows; never lowers them (the solution's metrics list what was raised)",
  lever_arm_b_m: 'antenna centre minus IMU in the body frame: x (forward), y (right)',
};

/** The unit a key's name carries (names end in their unit: _m_s2, _rad_s, _s, ...). */
export function unitOf(key: string): string {
  const table: [RegExp, string][] = [
    [/_m_s2_sqrt_hz$/, 'm/s²/√Hz'], [/_rad_s_sqrt_hz$/, 'rad/s/√Hz'], [/_m_sqrt_hz$/, 'm/√Hz'],
    [/_m_s2$/, 'm/s²'], [/_rad_s$/, 'rad/s'], [/_deg_s$/, 'deg/s'], [/_m_s$/, 'm/s'],
    [/_rad$/, 'rad'], [/_deg$/, 'deg'], [/_b_m$|_m$/, 'm'], [/_s$/, 's'],
  ];
  for (const [re, u] of table) if (re.test(key)) return u;
  return '';
}

/** The raw state of one configuration card, as strings and booleans read from the form. */
export interface ConfigFormValues {
  model: string;
  gps_solution: string;
  update_mode: UpdateMode;
  every_s: string;
  random_sigma_s: string;
  seed: string;
  observations: string[];
  outages: string;
  smoother: boolean;
  /** Other top-level keys (loop, velocity_method, use_reported_sd, interval_mean_inputs, ...). */
  extra: Record<string, string | boolean>;
  noise: Record<string, string>;
  /** Augmented settings; used only when model is "augmented". */
  augmented: Record<string, string | boolean>;
}

function parseNumber(key: string, s: string, errors: string[]): number {
  const x = Number(s);
  if (s.trim() === '' || !Number.isFinite(x)) errors.push(`${key}: not a number ("${s}")`);
  return x;
}

/**
 * Form values -> a configuration document for POST solutions:batch. The shapes follow the
 * defaults (boolean, string, number, number list); "augmented" is sent only with the augmented
 * model (the backend refuses nothing else, but the paper's LKF ignores it).
 */
export function buildConfig(v: ConfigFormValues, defaults: JsonObject): { config: JsonObject; errors: string[] } {
  const errors: string[] = [];
  const config: JsonObject = { model: v.model, gps_solution: v.gps_solution };
  config.update = v.update_mode === 'all_epochs' ? { all_epochs: true }
    : v.update_mode === 'random_sigma_s'
      ? { random_sigma_s: parseNumber('update.random_sigma_s', v.random_sigma_s, errors), seed: Math.round(parseNumber('update.seed', v.seed, errors)) }
      : { every_s: parseNumber('update.every_s', v.every_s, errors) };
  const upd = config.update as JsonObject;
  for (const k of ['every_s', 'random_sigma_s'])
    if (typeof upd[k] === 'number' && !((upd[k] as number) > 0)) errors.push(`update.${k}: must be > 0`);
  if (v.observations.length === 0) errors.push('observations: choose at least one');
  config.observations = [...v.observations];
  const out = parseOutages(v.outages);
  errors.push(...out.errors);
  config.outages_gps_sow = out.outages;
  config.smoother = v.smoother;
  for (const [k, raw] of Object.entries(v.extra)) {
    const d = defaults[k];
    if (typeof raw === 'boolean') config[k] = raw;
    else if (typeof d === 'string') config[k] = raw;
    else {
      try { config[k] = JSON.parse(raw) as Json; } catch { errors.push(`${k}: not valid JSON`); }
    }
  }
  const noise: JsonObject = {};
  for (const [k, raw] of Object.entries(v.noise)) noise[k] = parseNumber(`noise.${k}`, raw, errors);
  config.noise = noise;
  if (v.model === 'augmented') {
    const dAug = (defaults.augmented ?? {}) as JsonObject;
    const aug: JsonObject = {};
    for (const [k, raw] of Object.entries(v.augmented)) {
      const d = dAug[k];
      const key = `augmented.${k}`;
      if (typeof raw === 'boolean') aug[k] = raw;
      else if (typeof d === 'string') aug[k] = raw;
      else if (Array.isArray(d)) {
        const parts = raw.split(/[\s,;]+/).filter(Boolean);
        if (parts.length !== d.length) errors.push(`${key}: expected ${d.length} numbers, got "${raw}"`);
        aug[k] = parts.map((p) => parseNumber(key, p, errors));
      } else {
        const x = parseNumber(key, raw, errors);
        if (Number.isFinite(x) && x < 0) errors.push(`${key}: must be >= 0`);
        aug[k] = x;
      }
    }
    config.augmented = aug;
  }
  return { config, errors };
}

/** A value of the defaults as the text of its input (lists as "a, b"). */
export function valueText(v: Json | undefined): string {
  if (Array.isArray(v)) return v.map((x) => String(x)).join(', ');
  if (v === null || v === undefined) return '';
  return typeof v === 'object' ? JSON.stringify(v) : String(v);
}

export function updateMode(u: unknown): UpdateMode {
  const o = (u ?? {}) as Record<string, unknown>;
  if (o.all_epochs === true) return 'all_epochs';
  if (typeof o.random_sigma_s === 'number') return 'random_sigma_s';
  return 'every_s';
}

/** Deep merge of plain objects (arrays and scalars in patch replace). */
export function merge(base: JsonObject, patch: JsonObject): JsonObject {
  const out: JsonObject = { ...base };
  for (const [k, v] of Object.entries(patch)) {
    const b = out[k];
    if (k === 'update') out[k] = v; // a schedule is one of three shapes: replace, never merge
    else if (v && typeof v === 'object' && !Array.isArray(v) && b && typeof b === 'object' && !Array.isArray(b)) out[k] = merge(b as JsonObject, v as JsonObject);
    else out[k] = v;
  }
  return out;
}

/** "start-end" per line (GPS seconds of week) -> [[start, end], ...]; errors name the line. */
export function parseOutages(text: string): { outages: [number, number][]; errors: string[] } {
  const outages: [number, number][] = [];
  const errors: string[] = [];
  text.split('\n').forEach((line, i) => {
    const s = line.trim();
    if (!s) return;
    const m = s.match(/^([-+]?\d+(?:\.\d+)?)\s*(?:-|–|,|\s)\s*([-+]?\d+(?:\.\d+)?)$/);
    if (!m) { errors.push(`outages line ${i + 1}: expected "start - end" in GPS seconds of week, got "${s}"`); return; }
    const a = Number(m[1]);
    const b = Number(m[2]);
    if (!(b > a)) { errors.push(`outages line ${i + 1}: end ${b} must be after start ${a}`); return; }
    outages.push([a, b]);
  });
  return { outages, errors };
}

export function formatOutages(o: unknown): string {
  return Array.isArray(o) ? o.map((p) => (Array.isArray(p) ? `${p[0]} - ${p[1]}` : '')).filter(Boolean).join('\n') : '';
}
