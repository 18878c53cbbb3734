/**
 * The upload form built from GET /api/v1/formats (the core's format registry): which dropped file
 * is a recording's metadata, which file plays which role, the raw inputs of each metadata field
 * and the metadata document built from them. Pure (no DOM): the view renders what this returns.
 *
 * The core is the only judge of the values: this module only turns inputs into JSON (a number
 * that is not a number is named here); ranges, required keys and files are checked by the upload.
 * A dropped metadata document is kept as written wherever the form leaves it unchanged, keys the
 * form does not know included.
 */
import type { Json, JsonObject } from '../api/types';

export interface RoleDesc {
  key: string;
  description: string;
  required: boolean;
  extensions: string[];
}

export interface FieldDesc {
  name: string;
  type: string;
  description: string;
  required: boolean;
  default?: unknown;
  choices?: unknown[] | null;
  minimum?: number | null;
  maximum?: number | null;
  unit?: string | null;
}

export interface FormatDesc {
  name: string;
  title: string;
  description: string;
  metadata_file: string;
  format: string;
  roles: RoleDesc[];
  fields: FieldDesc[];
}

/** How a field is shown: the widget kind and its raw inputs (strings, one per input). */
export type Widget = 'number' | 'integer' | 'text' | 'boolean' | 'choice' | 'vector' | 'rotations' | 'columns' | 'number_or' | 'json';

export function widgetOf(f: FieldDesc): Widget {
  switch (f.type) {
    case 'number': return 'number';
    case 'integer': return 'integer';
    case 'string': return 'text';
    case 'boolean': return 'boolean';
    case 'choice': return f.choices && f.choices.length ? 'choice' : 'json';
    case 'rotations': return 'rotations';
    case 'columns': return f.choices && f.choices.length ? 'columns' : 'json';
    default:
      if (/^vector[1-9]$/.test(f.type)) return 'vector';
      return /^number_or_\w+$/.test(f.type) ? 'number_or' : 'json';
  }
}

/** The number of components of a 'vector<N>' field (vector3: 3). */
export function vectorLength(f: FieldDesc): number {
  return Number(f.type.replace(/^vector/, '')) || 3;
}

/** The word a 'number_or_<word>' field takes besides a number ('estimate'). */
export function orWord(f: FieldDesc): string {
  return f.type.replace(/^number_or_/, '');
}

export function deepEqual(a: unknown, b: unknown): boolean {
  if (a === b) return true;
  if (typeof a !== typeof b || a === null || b === null || typeof a !== 'object') return false;
  if (Array.isArray(a) !== Array.isArray(b)) return false;
  if (Array.isArray(a) && Array.isArray(b)) return a.length === b.length && a.every((v, i) => deepEqual(v, b[i]));
  const ao = a as Record<string, unknown>;
  const bo = b as Record<string, unknown>;
  const ka = Object.keys(ao);
  return ka.length === Object.keys(bo).length && ka.every((k) => k in bo && deepEqual(ao[k], bo[k]));
}

const isObject = (v: unknown): v is JsonObject => typeof v === 'object' && v !== null && !Array.isArray(v);

export function getDotted(doc: JsonObject, key: string): Json | undefined {
  let cur: Json | undefined = doc;
  for (const part of key.split('.')) {
    if (!isObject(cur)) return undefined;
    cur = cur[part];
  }
  return cur;
}

export function setDotted(doc: JsonObject, key: string, value: Json | undefined): void {
  const parts = key.split('.');
  let cur: JsonObject = doc;
  for (const part of parts.slice(0, -1)) {
    const next = cur[part];
    if (!isObject(next)) {
      if (value === undefined) return;
      cur[part] = {};
    }
    cur = cur[part] as JsonObject;
  }
  const last = parts[parts.length - 1] ?? '';
  if (value === undefined) delete cur[last];
  else cur[last] = value;
}

/** Drop objects left empty by removed nested file keys (gps_files.carrier_phase = {}). */
function pruneEmpty(doc: JsonObject, keys: string[]): void {
  for (const key of keys) {
    const parts = key.split('.');
    for (let n = parts.length - 1; n > 0; n--) {
      const parent = parts.slice(0, n).join('.');
      const v = getDotted(doc, parent);
      if (isObject(v) && Object.keys(v).length === 0) setDotted(doc, parent, undefined);
    }
  }
}

// ------------------------------------------------------------------------------- the raw inputs

const num = (v: unknown): v is number => typeof v === 'number' && Number.isFinite(v);
const numText = (v: unknown): string => (num(v) ? String(v) : '');

/** The raw inputs showing a value, or null when this widget cannot show it (then: JSON text). */
export function rawOf(f: FieldDesc, w: Widget, value: unknown): string[] | null {
  const none = value === undefined || value === null;
  switch (w) {
    case 'number':
    case 'integer':
      return none ? [''] : num(value) ? [String(value)] : null;
    case 'text':
      return none ? [''] : typeof value === 'string' ? [value] : null;
    case 'boolean':
      return none ? [''] : typeof value === 'boolean' ? [String(value)] : null;
    case 'choice': {
      if (none) return [''];
      const i = (f.choices ?? []).findIndex((c) => deepEqual(c, value));
      return i < 0 ? null : [String(i)];
    }
    case 'vector': {
      const n = vectorLength(f);
      if (none) return Array.from({ length: n }, () => '');
      return Array.isArray(value) && value.length === n && value.every(num) ? value.map(numText) : null;
    }
    case 'rotations':
      if (none) return [];
      if (!Array.isArray(value) || !value.every((r) => Array.isArray(r) && r.length === 3 && r.every(num))) return null;
      return (value as number[][]).flatMap((r) => r.map(numText));
    case 'columns': {
      const names = (f.choices ?? []).map(String);
      if (none) return names.map(() => '');
      if (!isObject(value) || !Object.entries(value).every(([k, v]) => names.includes(k) && Number.isInteger(v))) return null;
      return names.map((n) => (n in value ? String(value[n]) : ''));
    }
    case 'number_or':
      if (none) return [''];
      return num(value) || value === orWord(f) ? [String(value)] : null;
    case 'json':
      return none ? [''] : [JSON.stringify(value)];
  }
}

export type Parsed = { ok: true; value: Json | undefined } | { ok: false; problem: string };

function parseNumber(name: string, t: string, integer: boolean): Parsed {
  const s = t.trim();
  if (s === '') return { ok: true, value: undefined };
  const x = Number(s);
  if (!Number.isFinite(x)) return { ok: false, problem: `${name}: not a number: ${JSON.stringify(t)}` };
  if (integer && !Number.isInteger(x)) return { ok: false, problem: `${name}: not a whole number: ${s}` };
  return { ok: true, value: x };
}

/** The value of raw inputs (undefined: not set), or the input that is not readable. */
export function parseRaw(f: FieldDesc, w: Widget, raw: string[]): Parsed {
  const first = raw[0] ?? '';
  switch (w) {
    case 'number': return parseNumber(f.name, first, false);
    case 'integer': return parseNumber(f.name, first, true);
    case 'text': return { ok: true, value: first === '' ? undefined : first };
    case 'boolean': return { ok: true, value: first === '' ? undefined : first === 'true' };
    case 'choice': {
      if (first === '') return { ok: true, value: undefined };
      const c = (f.choices ?? [])[Number(first)];
      return c === undefined ? { ok: false, problem: `${f.name}: no choice ${first}` } : { ok: true, value: c as Json };
    }
    case 'vector':
    case 'rotations': {
      const rows: number[][] = [];
      const n = w === 'vector' ? vectorLength(f) : 3;
      for (let i = 0; i < raw.length; i += n) {
        const cells = raw.slice(i, i + n).map((s) => s.trim());
        if (cells.every((c) => c === '')) continue;
        const label = w === 'vector' ? f.name : `${f.name}[${rows.length}]`;
        const row: number[] = [];
        for (const [j, c] of cells.entries()) {
          const p = parseNumber(`${label}[${j}]`, c, false);
          if (!p.ok) return p;
          if (p.value === undefined) return { ok: false, problem: `${label}[${j}]: empty (give all ${n} values)` };
          row.push(p.value as number);
        }
        rows.push(row);
      }
      if (w === 'vector') return { ok: true, value: rows[0] };
      return { ok: true, value: rows.length ? rows : undefined };
    }
    case 'columns': {
      const names = (f.choices ?? []).map(String);
      const out: JsonObject = {};
      for (const [i, n] of names.entries()) {
        const p = parseNumber(`${f.name}.${n}`, raw[i] ?? '', true);
        if (!p.ok) return p;
        if (p.value !== undefined) out[n] = p.value;
      }
      return { ok: true, value: Object.keys(out).length ? out : undefined };
    }
    case 'number_or': {
      const s = first.trim();
      if (s === orWord(f)) return { ok: true, value: s };
      const p = parseNumber(f.name, s, false);
      return p.ok ? p : { ok: false, problem: `${f.name}: a number or '${orWord(f)}', got ${JSON.stringify(first)}` };
    }
    case 'json': {
      if (first.trim() === '') return { ok: true, value: undefined };
      try {
        return { ok: true, value: JSON.parse(first) as Json };
      } catch {
        return { ok: false, problem: `${f.name}: not valid JSON: ${first}` };
      }
    }
  }
}

// ------------------------------------------------------------------------ the form's state

export interface FieldState {
  widget: Widget;
  raw: string[];
  /** The raw inputs as first shown (from the dropped document or the default). */
  initial: string[];
}

export interface MetaFormState {
  format: FormatDesc;
  /** The dropped metadata document the form was filled from, and its file name. */
  source: { name: string; doc: JsonObject } | null;
  /** role key -> chosen file name ('' = none). */
  roles: Record<string, string>;
  fields: Record<string, FieldState>;
  /** Keys of the dropped document the form has no input for: kept as written. */
  kept: string[];
}

/** Roles' top-level keys and field names: what the form shows of a document. */
function shownKeys(format: FormatDesc): Set<string> {
  const s = new Set<string>(['format']);
  for (const r of format.roles) s.add(r.key.split('.')[0] ?? r.key);
  for (const f of format.fields) s.add(f.name);
  return s;
}

export function initialState(format: FormatDesc, names: ReadonlyArray<string>, source: { name: string; doc: JsonObject } | null): MetaFormState {
  const roles: Record<string, string> = {};
  if (source) {
    for (const r of format.roles) {
      const v = getDotted(source.doc, r.key);
      roles[r.key] = typeof v === 'string' ? v : '';
    }
  } else {
    Object.assign(roles, guessRoles(format, names));
  }
  const fields: Record<string, FieldState> = {};
  for (const f of format.fields) {
    let widget = widgetOf(f);
    const given = source && f.name in source.doc ? source.doc[f.name] : undefined;
    const value = source && f.name in source.doc ? given : f.default;
    let raw = rawOf(f, widget, value);
    if (raw === null) {  // a value this widget cannot show: shown (and kept) as JSON
      widget = 'json';
      raw = rawOf(f, 'json', value) ?? [''];
    }
    fields[f.name] = { widget, raw: [...raw], initial: [...raw] };
  }
  const shown = shownKeys(format);
  const kept = source ? Object.keys(source.doc).filter((k) => !shown.has(k)) : [];
  return { format, source, roles, fields, kept };
}

/**
 * The metadata document of the form: the dropped document (if any) with what the form changed.
 * A field left as first shown keeps the document's value (or stays absent: the core's default);
 * problems name the inputs that could not be read.
 */
export function buildDocument(st: MetaFormState): { doc: JsonObject; problems: string[] } {
  const base = st.source?.doc ?? {};
  const doc = JSON.parse(JSON.stringify(base)) as JsonObject;
  const problems: string[] = [];
  if (!('format' in doc)) doc.format = st.format.format;
  for (const r of st.format.roles) {
    const chosen = st.roles[r.key] ?? '';
    const was = getDotted(base, r.key);
    if (chosen === '' && typeof was !== 'string') continue;  // absent (or not a name): as written
    setDotted(doc, r.key, chosen === '' ? undefined : chosen);
  }
  pruneEmpty(doc, st.format.roles.map((r) => r.key));
  for (const f of st.format.fields) {
    const fs = st.fields[f.name];
    if (!fs) continue;
    const inBase = f.name in base;
    if (deepEqual(fs.raw, fs.initial)) {
      if (!inBase) {
        // untouched and absent: the core's default applies, unless a value must be given
        const p = parseRaw(f, fs.widget, fs.raw);
        if (p.ok && p.value !== undefined && !deepEqual(p.value, f.default)) doc[f.name] = p.value;
      }
      continue;
    }
    const p = parseRaw(f, fs.widget, fs.raw);
    if (!p.ok) { problems.push(p.problem); continue; }
    if (p.value === undefined) delete doc[f.name];
    else doc[f.name] = p.value;
  }
  return { doc, problems };
}

// ------------------------------------------------------------------ files: metadata and roles

const lower = (s: string) => s.toLowerCase();

/**
 * The dropped metadata document: a JSON file named as a format's metadata file (or ending in
 * ".<metadata file>", like drive_0708.imulog.json), or any JSON object whose "format" is a
 * registered format's. The exact name wins; notes say what else was found.
 */
export function findMetadata(formats: ReadonlyArray<FormatDesc>, jsonFiles: ReadonlyArray<{ name: string; text: string }>):
  { found: { name: string; doc: JsonObject; format: FormatDesc } | null; notes: string[] } {
  const hits: { name: string; doc: JsonObject; format: FormatDesc; exact: boolean }[] = [];
  const notes: string[] = [];
  for (const f of jsonFiles) {
    const byName = formats.find((e) => f.name === e.metadata_file || lower(f.name).endsWith('.' + lower(e.metadata_file)));
    let doc: unknown;
    try {
      doc = JSON.parse(f.text);
    } catch {
      if (byName) notes.push(`${f.name} is not valid JSON: it is sent as it is and the upload names the error`);
      continue;
    }
    if (!isObject(doc)) continue;
    const byTag = formats.find((e) => doc !== null && (doc as JsonObject).format === e.format);
    const format = byTag ?? byName;
    if (format) hits.push({ name: f.name, doc, format, exact: f.name === format.metadata_file });
  }
  hits.sort((a, b) => Number(b.exact) - Number(a.exact));
  const [first, ...rest] = hits;
  for (const r of rest) notes.push(`${r.name} is a metadata file too (${r.format.title}); only ${first?.name} is used`);
  return { found: first ? { name: first.name, doc: first.doc, format: first.format } : null, notes };
}

const STOP = new Set(['file', 'files']);

function tokens(s: string): string[] {
  return lower(s).split(/[^a-z0-9]+|(?<=[a-z])(?=[0-9])|(?<=[0-9])(?=[a-z])/).filter((t) => t && !STOP.has(t));
}

/** Words of a role key, with the initials of multi-word parts (carrier_phase -> cp). */
function keyTokens(key: string): string[] {
  const out = tokens(key);
  for (const part of key.split('.')) {
    const words = part.split('_').filter((w) => w && !STOP.has(w));
    if (words.length > 1) out.push(words.map((w) => w[0]).join(''));
  }
  return out;
}

function fits(role: RoleDesc, name: string): boolean {
  return role.extensions.length === 0 || role.extensions.some((e) => lower(name).endsWith(lower(e)));
}

/** Files for the roles of a format, from their extensions and names (a sidecar of an assigned
 * file, like imu.csv.tag of imu.csv, goes with it). Every file plays at most one role. */
export function guessRoles(format: FormatDesc, names: ReadonlyArray<string>): Record<string, string> {
  const out: Record<string, string> = Object.fromEntries(format.roles.map((r) => [r.key, '']));
  const free = new Set(names.filter((n) => n !== format.metadata_file));
  const open = new Set(format.roles.map((r) => r.key));
  for (;;) {
    let best: { key: string; name: string; score: number } | null = null;
    for (const role of format.roles) {
      if (!open.has(role.key)) continue;
      const kt = keyTokens(role.key);
      for (const n of free) {
        if (!fits(role, n)) continue;
        const nt = new Set(tokens(n));
        let score = kt.filter((t) => nt.has(t)).length + (role.required ? 0.5 : 0);
        if (Object.values(out).some((a) => a && n !== a && n.startsWith(a))) score += 2;
        if (!best || score > best.score) best = { key: role.key, name: n, score };
      }
    }
    if (!best) return out;
    out[best.key] = best.name;
    open.delete(best.key);
    free.delete(best.name);
  }
}

/** The format the files most likely are (no metadata among them): every required role filled. */
export function guessFormat(formats: ReadonlyArray<FormatDesc>, names: ReadonlyArray<string>): FormatDesc | null {
  let best: { f: FormatDesc; score: number } | null = null;
  for (const f of formats) {
    const roles = guessRoles(f, names);
    const complete = f.roles.every((r) => !r.required || roles[r.key]);
    const score = (complete ? 100 : 0) + Object.values(roles).filter(Boolean).length;
    if (!best || score > best.score) best = { f, score };
  }
  return best ? best.f : null;
}

/** The form input a server error detail of the metadata file belongs to (field or role key). */
export function inputOfDetail(format: FormatDesc, field: string | null): string | null {
  if (!field) return null;
  const role = format.roles.find((r) => field === r.key || field.startsWith(r.key + '.'));
  if (role) return role.key;
  const f = format.fields.find((x) => field === x.name || field.startsWith(x.name + '.') || field.startsWith(x.name + '['));
  return f ? f.name : null;
}
