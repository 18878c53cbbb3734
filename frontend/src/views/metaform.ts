/**
 * The metadata fieldset of the upload page, rendered from a format of GET /formats: one select per
 * file role, one input (or row of inputs) per metadata field with its description, unit and default,
 * and the keys of a dropped document the form does not show (kept as written).
 */
import { buildDocument, type FieldDesc, type FieldState, type MetaFormState, orWord, vectorLength } from '../lib/metaform';
import { clear, h } from '../ui/dom';

export const idOf = (key: string): string => key.replace(/[^A-Za-z0-9_-]/g, '-');

function label(f: FieldDesc): string {
  return f.unit ? `${f.name} (${f.unit})` : f.name;
}

function help(f: FieldDesc): string {
  const parts = [f.description];
  if (f.required) parts.push('required');
  else if (f.default !== undefined && f.default !== null) parts.push(`default ${JSON.stringify(f.default)}`);
  if (f.minimum != null || f.maximum != null) parts.push(`range ${f.minimum ?? '−∞'} … ${f.maximum ?? '∞'}`);
  return parts.join('; ');
}

export interface MetaFieldset {
  el: HTMLElement;
  /** The state with every input read back. */
  read: () => MetaFormState;
  /** Show a server message under the input it names (false when there is none). */
  showError: (input: string, message: string) => boolean;
}

/** Inputs of one field; `read` returns its raw strings. */
function fieldInputs(f: FieldDesc, fs: FieldState): { el: HTMLElement; read: () => string[] } {
  const id = `meta-field-${idOf(f.name)}`;
  const numAttrs = (i: number | null, v: string) => ({
    id: i === null ? id : `${id}-${i}`, type: 'number', step: fs.widget === 'integer' ? '1' : 'any', value: v,
    min: f.minimum ?? undefined, max: f.maximum ?? undefined,
  });
  switch (fs.widget) {
    case 'number':
    case 'integer': {
      const inp = h('input', numAttrs(null, fs.raw[0] ?? ''));
      return { el: inp, read: () => [inp.value] };
    }
    case 'text':
    case 'number_or':
    case 'json': {
      const inp = h('input', { id, type: 'text', value: fs.raw[0] ?? '', placeholder: fs.widget === 'number_or' ? `a number or ${orWord(f)}` : fs.widget === 'json' ? 'JSON' : '' });
      if (fs.widget === 'json') inp.dataset.json = '1';
      return { el: inp, read: () => [inp.value] };
    }
    case 'boolean': {
      const sel = h('select', { id }, h('option', { value: '' }, '(not set)'), h('option', { value: 'true' }, 'true'), h('option', { value: 'false' }, 'false'));
      sel.value = fs.raw[0] ?? '';
      return { el: sel, read: () => [sel.value] };
    }
    case 'choice': {
      const sel = h('select', { id }, h('option', { value: '' }, '(not set)'),
        (f.choices ?? []).map((c, i) => h('option', { value: String(i) }, typeof c === 'string' ? JSON.stringify(c).slice(1, -1) || '""' : JSON.stringify(c))));
      sel.value = fs.raw[0] ?? '';
      return { el: sel, read: () => [sel.value] };
    }
    case 'vector': {
      const ins = Array.from({ length: vectorLength(f) }, (_, i) => h('input', numAttrs(i, fs.raw[i] ?? '')));
      return { el: h('div', { class: 'vec3' }, ins), read: () => ins.map((x) => x.value) };
    }
    case 'columns': {
      const names = (f.choices ?? []).map(String);
      const ins = names.map((n, i) => h('input', { id: `${id}-${idOf(n)}`, type: 'number', step: '1', min: '0', value: fs.raw[i] ?? '' }));
      return {
        el: h('div', { class: 'grid3' }, names.map((n, i) => h('div', { class: 'field' }, h('label', { for: `${id}-${idOf(n)}` }, n), ins[i]))),
        read: () => ins.map((x) => x.value),
      };
    }
    case 'rotations': {
      const host = h('div', { id: `${id}-rows` });
      let seq = 0;
      const addRow = (vals: string[]) => {
        const n = seq++;
        const row = h('div', { class: 'vec3 vec-row' },
          [0, 1, 2].map((i) => h('input', { id: `${id}-${n}-${i}`, type: 'number', step: 'any', value: vals[i] ?? '', min: f.minimum ?? undefined, max: f.maximum ?? undefined })),
          h('button', { type: 'button', class: 'secondary small', onclick: () => row.remove() }, 'Remove'));
        host.append(row);
      };
      for (let i = 0; i < fs.raw.length; i += 3) addRow(fs.raw.slice(i, i + 3));
      const add = h('button', { type: 'button', class: 'secondary small', id: `${id}-add`, onclick: () => addRow(['', '', '']) }, 'Add a row');
      return {
        el: h('div', {}, host, add),
        read: () => Array.from(host.querySelectorAll<HTMLElement>('.vec-row')).flatMap((r) => Array.from(r.querySelectorAll('input')).map((x) => x.value)),
      };
    }
  }
}

export function metaFieldset(st: MetaFormState, names: ReadonlyArray<string>): MetaFieldset {
  const fmt = st.format;
  const errs = new Map<string, HTMLElement>();
  const errLine = (key: string) => {
    const el = h('div', { class: 'field-errors', 'data-for': key });
    errs.set(key, el);
    return el;
  };
  const roleSelects = fmt.roles.map((r) => {
    const chosen = st.roles[r.key] ?? '';
    const opts = names.filter((n) => n !== fmt.metadata_file && (r.extensions.length === 0 || r.extensions.some((e) => n.toLowerCase().endsWith(e.toLowerCase()))));
    const others = names.filter((n) => n !== fmt.metadata_file && !opts.includes(n));
    const sel = h('select', { id: `meta-role-${idOf(r.key)}`, 'data-role': r.key },
      h('option', { value: '' }, r.required ? '(choose a file)' : '(none)'),
      opts.map((n) => h('option', { value: n }, n)),
      others.length ? h('optgroup', { label: 'other files' }, others.map((n) => h('option', { value: n }, n))) : null,
      chosen && !names.includes(chosen) ? h('option', { value: chosen }, `${chosen} (not among the files)`) : null);
    sel.value = chosen;
    return { r, sel };
  });
  const inputs = fmt.fields.map((f) => {
    const fs = st.fields[f.name] ?? { widget: 'json' as const, raw: [''], initial: [''] };
    const w = fieldInputs(f, fs);
    return {
      f, fs, w,
      el: h('div', { class: 'field', 'data-field': f.name },
        h('label', { for: `meta-field-${idOf(f.name)}` + (fs.widget === 'vector' ? '-0' : fs.widget === 'columns' ? `-${idOf(String((f.choices ?? [])[0] ?? ''))}` : fs.widget === 'rotations' ? '-0-0' : '') }, label(f)),
        w.el, h('small', { class: 'muted' }, help(f)), errLine(f.name)),
    };
  });
  const legend = st.source
    ? `${fmt.title}: filled from ${st.source.name}; review, then it is sent as ${fmt.metadata_file}`
    : `${fmt.title}: describe the files (sent as ${fmt.metadata_file})`;
  const kept = st.kept.length && st.source
    ? h('div', { class: 'note', id: 'meta-kept' }, h('strong', {}, 'Kept as written (the form has no input for these keys): '),
      h('ul', {}, st.kept.map((k) => h('li', {}, h('code', {}, k), ' = ', h('code', {}, JSON.stringify(st.source?.doc[k]))))))
    : null;
  const el = h('fieldset', { id: 'meta-form', class: 'card', 'data-format': fmt.name },
    h('legend', {}, legend),
    h('p', { class: 'muted' }, fmt.description),
    h('h3', {}, 'Files'),
    h('div', { class: 'grid3' }, roleSelects.map(({ r, sel }) => h('div', { class: 'field', 'data-field': r.key },
      h('label', { for: sel.id }, `${r.key}${r.required ? '' : ' (optional)'}`), sel,
      h('small', { class: 'muted' }, r.description), errLine(r.key)))),
    h('h3', {}, 'Settings'),
    h('div', { class: 'meta-fields' }, inputs.map((x) => x.el)),
    kept);

  const read = (): MetaFormState => ({
    ...st,
    roles: Object.fromEntries(roleSelects.map(({ r, sel }) => [r.key, sel.value])),
    fields: Object.fromEntries(inputs.map(({ f, fs, w }) => [f.name, { ...fs, raw: w.read() }])),
  });
  const showError = (input: string, message: string): boolean => {
    const host = errs.get(input);
    if (!host) return false;
    host.append(h('div', { class: 'error-line', role: 'alert' }, message));
    host.closest('.field')?.classList.add('has-error');
    return true;
  };
  return { el, read, showError };
}

/** The document the fieldset describes now (for the submit). */
export function documentOf(fs: MetaFieldset): ReturnType<typeof buildDocument> {
  return buildDocument(fs.read());
}

export function clearErrors(fs: MetaFieldset): void {
  fs.el.querySelectorAll('.field-errors').forEach((e) => clear(e));
  fs.el.querySelectorAll('.has-error').forEach((e) => e.classList.remove('has-error'));
}
