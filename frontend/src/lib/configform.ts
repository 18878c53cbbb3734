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
 * model (the paper's LKF ignores it). Only what cannot be read is an error here (a number that is
 * not a number): ranges, choices and required entries are judged by the core's parser, whose
 * messages the API returns (GET /config/defaults lists them for the inputs).
 */
export function buildConfig(v: ConfigFormValues, defaults: JsonObject): { config: JsonObject; errors: string[] } {
  const errors: string[] = [];
  const config: JsonObject = { model: v.model, gps_solution: v.gps_solution };
  config.update = v.update_mode === 'all_epochs' ? { all_epochs: true }
    : v.update_mode === 'random_sigma_s'
      ? { random_sigma_s: parseNumber('update.random_sigma_s', v.random_sigma_s, errors), seed: Math.round(parseNumber('update.seed', v.seed, errors)) }
      : { every_s: parseNumber('update.every_s', v.every_s, errors) };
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
        aug[k] = raw.split(/[\s,;]+/).filter(Boolean).map((p) => parseNumber(key, p, errors));
      } else {
        aug[k] = parseNumber(key, raw, errors);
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

/** "start-end" per line (GPS seconds of week) -> [[start, end], ...]; unreadable lines are named. */
export function parseOutages(text: string): { outages: [number, number][]; errors: string[] } {
  const outages: [number, number][] = [];
  const errors: string[] = [];
  text.split('\n').forEach((line, i) => {
    const s = line.trim();
    if (!s) return;
    const m = s.match(/^([-+]?\d+(?:\.\d+)?)\s*(?:-|–|,|\s)\s*([-+]?\d+(?:\.\d+)?)$/);
    if (!m) { errors.push(`outages line ${i + 1}: expected "start - end" in GPS seconds of week, got "${s}"`); return; }
    outages.push([Number(m[1]), Number(m[2])]); // the order is the core's to judge
  });
  return { outages, errors };
}

export function formatOutages(o: unknown): string {
  return Array.isArray(o) ? o.map((p) => (Array.isArray(p) ? `${p[0]} - ${p[1]}` : '')).filter(Boolean).join('\n') : '';
}
