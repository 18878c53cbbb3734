/** Pure helpers of the configure form: presets and update-schedule naming. */
import type { JsonObject } from '../api/types';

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
];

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
