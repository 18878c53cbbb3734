/** Flatten nested objects to dotted keys ({a:{b:1}} -> {"a.b": 1}); arrays stay values. */
export function flatten(obj: unknown, prefix = '', out: Record<string, unknown> = {}): Record<string, unknown> {
  if (obj !== null && typeof obj === 'object' && !Array.isArray(obj)) {
    for (const [k, v] of Object.entries(obj as Record<string, unknown>)) flatten(v, prefix ? `${prefix}.${k}` : k, out);
  } else if (prefix) {
    out[prefix] = obj;
  }
  return out;
}

export interface DiffRow {
  key: string;
  values: unknown[];
  differs: boolean;
}

function same(a: unknown, b: unknown): boolean {
  return JSON.stringify(a) === JSON.stringify(b);
}

/** Keys whose value is one of several shapes (a schedule): never filled in from the defaults. */
const UNION_KEYS = new Set(['update']);

/**
 * A configuration with the defaults filled in where a key is absent (a paper-LKF solution stores
 * no `augmented` block; the augmented model runs with its defaults), so that comparing it with a
 * configuration that spells the defaults out shows no difference.
 */
export function withDefaults(config: unknown, defaults: unknown): unknown {
  const isObj = (v: unknown): v is Record<string, unknown> => v !== null && typeof v === 'object' && !Array.isArray(v);
  if (!isObj(defaults) || !isObj(config)) return config === undefined ? defaults : config;
  const out: Record<string, unknown> = { ...config };
  for (const [k, d] of Object.entries(defaults)) {
    if (!(k in out)) out[k] = d;
    else if (isObj(d) && isObj(out[k]) && !UNION_KEYS.has(k)) out[k] = withDefaults(out[k], d);
  }
  return out;
}

/**
 * Rows of a side-by-side configuration table; differs = not every configuration has the same
 * value. With `defaults`, absent keys count as their default (defaults equal to each other are
 * not differences).
 */
export function configDiff(configs: ReadonlyArray<unknown>, defaults?: unknown): DiffRow[] {
  const flat = configs.map((c) => flatten(defaults === undefined ? c : withDefaults(c, defaults)));
  const keys = [...new Set(flat.flatMap((f) => Object.keys(f)))].sort();
  return keys.map((key) => {
    const values = flat.map((f) => f[key]);
    const differs = values.some((v) => !same(v, values[0]));
    return { key, values, differs };
  });
}

export function formatValue(v: unknown): string {
  if (v === undefined) return '—';
  if (typeof v === 'string') return v;
  if (typeof v === 'boolean') return v ? 'yes' : 'no';
  if (typeof v === 'number') return Number.isInteger(v) ? String(v) : String(Number(v.toPrecision(6)));
  if (Array.isArray(v) && v.length === 0) return 'none';
  return JSON.stringify(v);
}
