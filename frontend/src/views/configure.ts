/** The configure form: one card per configuration, started together with solutions:batch. */
import { api } from '../api/client';
import type { ConfigDefaults, ConfigKey, Json, JsonObject } from '../api/types';
import {
  buildConfig, formatOutages, merge, PRESETS, unitOf, updateMode, valueText,
  type ConfigFormValues, type UpdateMode,
} from '../lib/configform';
import { clear, errorBox, h } from '../ui/dom';
import { errorOf } from './common';

let cardSeq = 0;

/** Choices, ranges and help of a configuration key: GET /config/defaults (fusion.config.config_schema). */
function keyInfo(defaults: ConfigDefaults, key: string): ConfigKey | undefined {
  return defaults.keys.find((k) => k.key === key);
}

function choicesOf(defaults: ConfigDefaults, key: string, fallback: string): string[] {
  const c = keyInfo(defaults, key)?.choices;
  return c && c.length ? c.map(String) : [fallback];
}

/** min / max attributes of a number input (the browser's hints; the core judges). */
function rangeAttrs(defaults: ConfigDefaults, key: string): { min?: string; max?: string } {
  const k = keyInfo(defaults, key);
  return {
    ...(k?.minimum != null ? { min: String(k.minimum) } : {}),
    ...(k?.maximum != null ? { max: String(k.maximum) } : {}),
  };
}

class ConfigCard {
  readonly el: HTMLElement;
  private readonly n = ++cardSeq;
  private readonly inputs = new Map<string, HTMLInputElement | HTMLSelectElement | HTMLTextAreaElement>();

  constructor(
    private readonly defaults: ConfigDefaults,
    initial: JsonObject,
    name: string,
    gpsKinds: string[],
    onRemove: (c: ConfigCard) => void,
  ) {
    const id = (k: string) => `cfg${this.n}-${k.replace(/\./g, '-')}`;
    const desc = (k: string) => keyInfo(this.defaults, k)?.description || this.defaults.descriptions[k];
    const field = (key: string, label: string, input: HTMLInputElement | HTMLSelectElement | HTMLTextAreaElement, hint?: string) => {
      input.id = id(key);
      input.dataset.key = key;
      this.inputs.set(key, input);
      return h('div', { class: 'field' }, h('label', { for: input.id }, label), input, hint ? h('small', { class: 'muted' }, hint) : null);
    };
    const dflt = this.defaults.config;
    const nameIn = h('input', { type: 'text', value: name, class: 'cfg-name' });
    const kinds = choicesOf(this.defaults, 'gps_solution', String(dflt.gps_solution)).filter((k) => gpsKinds.length === 0 || gpsKinds.includes(k));
    const kindSel = h('select', {}, kinds.map((k) => h('option', { value: k, selected: k === initial.gps_solution }, k)));
    const upd = (initial.update ?? {}) as Record<string, Json>;
    const mode = updateMode(upd);
    const modeSel = h('select', {}, [['every_s', 'every N s'], ['random_sigma_s', 'random (σ s)'], ['all_epochs', 'all epochs']].map(([v, l]) => h('option', { value: v, selected: v === mode }, l)));
    const every = h('input', { type: 'number', step: 'any', ...rangeAttrs(this.defaults, 'update.every_s'), value: String(typeof upd.every_s === 'number' ? upd.every_s : keyInfo(this.defaults, 'update.every_s')?.default ?? 1) });
    const sigma = h('input', { type: 'number', step: 'any', ...rangeAttrs(this.defaults, 'update.random_sigma_s'), value: String(typeof upd.random_sigma_s === 'number' ? upd.random_sigma_s : keyInfo(this.defaults, 'update.random_sigma_s')?.default ?? 4) });
    const seed = h('input', { type: 'number', step: '1', ...rangeAttrs(this.defaults, 'update.seed'), value: String(typeof upd.seed === 'number' ? upd.seed : 1) });
    const obs = Array.isArray(initial.observations) ? (initial.observations as string[]) : ['position'];
    const obsBoxes = choicesOf(this.defaults, 'observations', 'position').map((o) => {
      const cb = h('input', { type: 'checkbox', id: id(`obs-${o}`), value: o, checked: obs.includes(o) });
      this.inputs.set(`observations.${o}`, cb);
      return h('label', { class: 'check', for: cb.id }, cb, ` ${o}`);
    });
    const outages = h('textarea', { rows: 2, placeholder: 'start - end (GPS s of week), one a line' });
    outages.value = formatOutages(initial.outages_gps_sow);
    const extra: HTMLElement[] = [];
    for (const [k, v] of Object.entries(dflt)) {
      if (['gps_solution', 'update', 'observations', 'outages_gps_sow', 'noise', 'model', 'smoother', 'augmented'].includes(k)) continue;
      const cur = initial[k] ?? v;
      if (typeof v === 'boolean') {
        const cb = h('input', { type: 'checkbox', checked: cur === true });
        extra.push(field(k, k, cb, desc(k)));
      } else if (typeof v === 'string') {
        const opts = choicesOf(this.defaults, k, v);
        extra.push(field(k, k, h('select', {}, opts.map((o) => h('option', { value: o, selected: o === cur }, o))), desc(k)));
      } else {
        const inp = h('input', { type: 'text', value: JSON.stringify(cur) });
        inp.dataset.json = '1';
        extra.push(field(k, k, inp, desc(k)));
      }
    }
    const modelSel = h('select', { class: 'cfg-model' }, choicesOf(this.defaults, 'model', String(dflt.model)).map((m) => h('option', { value: m, selected: m === (initial.model ?? dflt.model) }, m)));
    const smootherCb = h('input', { type: 'checkbox', class: 'cfg-smoother', checked: initial.smoother === true });
    const augD = (dflt.augmented ?? {}) as Record<string, Json>;
    const augI = (initial.augmented ?? {}) as Record<string, Json>;
    const augFields = Object.entries(augD).map(([k, v]) => {
      const cur = augI[k] ?? v;
      const unit = unitOf(k);
      const label = `${k}${unit ? ` (${unit})` : ''}`;
      const text = desc(`augmented.${k}`);
      const help = `default ${valueText(v)}${text ? ' — ' + text : ''}`;
      if (typeof v === 'boolean') return field(`augmented.${k}`, label, h('input', { type: 'checkbox', checked: cur === true }), help);
      if (typeof v === 'string') {
        const opts = choicesOf(this.defaults, `augmented.${k}`, v);
        return field(`augmented.${k}`, label, h('select', {}, opts.map((o) => h('option', { value: o, selected: o === cur }, o))), help);
      }
      if (Array.isArray(v)) return field(`augmented.${k}`, label, h('input', { type: 'text', value: valueText(cur) }), help);
      return field(`augmented.${k}`, label, h('input', { type: 'number', step: 'any', ...rangeAttrs(this.defaults, `augmented.${k}`), value: valueText(cur) }), help);
    });
    const augBox = h('details', { class: 'augmented-settings' },
      h('summary', {}, 'Augmented model settings (defaults shown)'),
      h('p', { class: 'muted' }, desc('augmented') ?? ''),
      h('div', { class: 'grid3' }, augFields));
    const syncModel = () => { augBox.hidden = modelSel.value !== 'augmented'; };
    modelSel.addEventListener('change', syncModel);
    syncModel();
    const noiseD = (dflt.noise ?? {}) as Record<string, Json>;
    const noiseI = (initial.noise ?? {}) as Record<string, Json>;
    const noise = Object.entries(noiseD).map(([k, v]) => {
      const inp = h('input', { type: 'number', step: 'any', ...rangeAttrs(this.defaults, `noise.${k}`), value: String(noiseI[k] ?? v) });
      const unit = k.endsWith('_m_s') ? 'm/s' : k.endsWith('_m') ? 'm' : k.endsWith('_rad') ? 'rad' : '';
      return field(`noise.${k}`, `${k}${unit ? ` (${unit})` : ''}`, inp, `default ${v}${desc(`noise.${k}`) ? ' — ' + desc(`noise.${k}`) : ''}`);
    });
    this.el = h('fieldset', { class: 'card config-card' },
      h('legend', {}, `Configuration ${this.n}`),
      h('div', { class: 'grid3' },
        field('name', 'Name', nameIn),
        field('model', 'Filter model', modelSel, desc('model')),
        field('smoother', 'RTS smoother', smootherCb, desc('smoother')),
        field('gps_solution', 'GPS solution', kindSel, desc('gps_solution')),
        field('update.mode', 'Update schedule', modeSel, desc('update')),
        field('update.every_s', 'every (s)', every),
        field('update.random_sigma_s', 'random σ (s)', sigma),
        field('update.seed', 'seed', seed)),
      h('div', { class: 'field' }, h('span', { class: 'label' }, 'Observations'), h('div', { class: 'row' }, obsBoxes)),
      field('outages_gps_sow', 'GPS outages', outages, desc('outages_gps_sow')),
      h('div', { class: 'grid3' }, extra),
      h('details', {}, h('summary', {}, 'Noise (paper defaults shown)'), h('div', { class: 'grid3' }, noise)),
      augBox,
      h('div', { class: 'row' }, h('button', { type: 'button', class: 'secondary small', onclick: () => onRemove(this) }, 'Remove')),
    );
  }

  /** The raw form state (strings and booleans); buildConfig turns it into a configuration. */
  values(): ConfigFormValues {
    const get = (k: string) => this.inputs.get(k);
    const val = (k: string) => get(k)?.value ?? '';
    const raw = (inp: HTMLInputElement | HTMLSelectElement | HTMLTextAreaElement): string | boolean =>
      inp instanceof HTMLInputElement && inp.type === 'checkbox' ? inp.checked : inp.value;
    const v: ConfigFormValues = {
      model: val('model'), gps_solution: val('gps_solution'), update_mode: val('update.mode') as UpdateMode,
      every_s: val('update.every_s'), random_sigma_s: val('update.random_sigma_s'), seed: val('update.seed'),
      observations: choicesOf(this.defaults, 'observations', 'position').filter((o) => (get(`observations.${o}`) as HTMLInputElement | undefined)?.checked),
      outages: val('outages_gps_sow'), smoother: (get('smoother') as HTMLInputElement | undefined)?.checked === true,
      extra: {}, noise: {}, augmented: {},
    };
    for (const [k, inp] of this.inputs) {
      if (k.startsWith('noise.')) v.noise[k.slice(6)] = inp.value;
      else if (k.startsWith('augmented.')) v.augmented[k.slice(10)] = raw(inp);
      else if (!k.includes('.') && !['name', 'model', 'smoother', 'gps_solution', 'outages_gps_sow'].includes(k)) v.extra[k] = raw(inp);
    }
    return v;
  }

  read(): { name: string; config: JsonObject; errors: string[] } {
    const { config, errors } = buildConfig(this.values(), this.defaults.config);
    return { name: (this.inputs.get('name')?.value ?? '').trim(), config, errors };
  }
}

export function configureForm(recordingId: string, defaults: ConfigDefaults, gpsKinds: string[], onStarted: () => void): HTMLElement {
  const cards: ConfigCard[] = [];
  const host = h('div', { class: 'config-cards' });
  const msg = h('div', { 'aria-live': 'polite' });
  const remove = (c: ConfigCard) => {
    const i = cards.indexOf(c);
    if (i >= 0) { cards.splice(i, 1); c.el.remove(); }
  };
  const add = (name: string, patch: JsonObject) => {
    const c = new ConfigCard(defaults, merge(defaults.config, patch), name, gpsKinds, remove);
    cards.push(c);
    host.append(c.el);
    c.el.querySelector<HTMLInputElement>('.cfg-name')?.focus();
  };
  const presets = PRESETS.filter((p) => gpsKinds.length === 0 || gpsKinds.includes(String(p.patch.gps_solution)));
  const start = h('button', { type: 'submit', id: 'start-configs' }, 'Start');
  const form = h('form', { id: 'configure-form' },
    h('div', { class: 'row' }, h('span', {}, 'Add:'),
      h('button', { type: 'button', class: 'secondary small', onclick: () => add(`config ${cards.length + 1}`, {}) }, 'defaults'),
      presets.map((p) => h('button', { type: 'button', class: 'secondary small preset', 'data-preset': p.name, onclick: () => add(p.name, p.patch) }, p.name))),
    host, h('div', { class: 'row' }, start), msg);
  form.addEventListener('submit', async (e) => {
    e.preventDefault();
    clear(msg);
    const read = cards.map((c) => c.read());
    const errs = read.flatMap((r, i) => r.errors.map((m) => `configuration ${i + 1}: ${m}`));
    if (cards.length === 0) errs.push('add at least one configuration');
    if (errs.length) {
      msg.append(errorBox('Please fix:', errs.map((m) => ({ file: null, line: null, epoch: null, field: null, message: m }))));
      return;
    }
    start.disabled = true;
    try {
      const res = await api.createSolutions(recordingId, read.map((r) => ({ name: r.name || undefined, config: r.config })));
      msg.append(h('p', { class: 'ok', role: 'status' }, `Started ${res.items.length} solution${res.items.length === 1 ? '' : 's'}.`));
      cards.splice(0).forEach((c) => c.el.remove());
      onStarted();
    } catch (err) {
      const b = errorOf(err);
      msg.append(errorBox(b.message, b.details));
    } finally {
      start.disabled = false;
    }
  });
  add(presets[0]?.name ?? 'config 1', presets[0]?.patch ?? {});
  return form;
}
