/**
 * Upload the files of a recording: drop them, choose files, or choose a folder. The form is built
 * from GET /formats (the core's format registry): a dropped metadata file (run.json, imulog.json,
 * or any JSON naming a registered format, like drive_0708.imulog.json) fills it for review; without
 * one, the files' roles are guessed and the settings start at the format's defaults. The reviewed
 * document is sent under the format's metadata file name. Per-file progress; the server's
 * validation messages are shown under the file and the form field they name.
 */
import { api, ApiError } from '../api/client';
import { uploadRecording } from '../api/upload';
import type { ErrorDetail, FormatInfo } from '../api/types';
import {
  deepEqual, findMetadata, type FormatDesc, guessFormat, initialState, inputOfDetail, type MetaFormState,
} from '../lib/metaform';
import { clear, errorBox, h, progressBar } from '../ui/dom';
import { errorOf } from './common';
import { clearErrors, documentOf, type MetaFieldset, metaFieldset } from './metaform';

const IGNORED = /^(\.|thumbs\.db$|desktop\.ini$)/i;

export function uploadView(root: HTMLElement): void {
  let files: File[] = [];
  let formats: FormatDesc[] = [];
  let rows = new Map<string, { bar: HTMLElement; msg: HTMLElement }>();
  let meta: { st: MetaFormState; fs: MetaFieldset } | null = null;
  let notes: string[] = [];
  let kindTouched = false;
  let seq = 0;
  const fileInput = h('input', { type: 'file', id: 'file-input', multiple: true, class: 'visually-hidden' });
  const dirInput = h('input', { type: 'file', id: 'dir-input', multiple: true, class: 'visually-hidden' });
  dirInput.setAttribute('webkitdirectory', '');
  const list = h('div', { id: 'file-list' });
  const general = h('div', { id: 'upload-errors', 'aria-live': 'polite' });
  const overall = h('div', { id: 'upload-overall' });
  const kindSel = h('select', { id: 'meta-kind' });
  const kindRow = h('div', { class: 'field', id: 'meta-kind-row', hidden: true },
    h('label', { for: 'meta-kind' }, 'The files are'), kindSel);
  const metaHost = h('div', { id: 'meta-host' });
  const notesBox = h('div', { id: 'meta-notes' });
  const nameIn = h('input', { id: 'rec-name', type: 'text', placeholder: 'default: the folder name' });
  const tagsIn = h('input', { id: 'rec-tags', type: 'text', placeholder: 'comma separated' });
  const submit = h('button', { type: 'submit', id: 'upload-submit', disabled: true }, 'Upload');

  const names = () => files.map((f) => f.name);
  /** The files sent: the dropped ones without the metadata source (it is sent reviewed). */
  const dataFiles = () => files.filter((f) => !meta || (f.name !== meta.st.source?.name && f.name !== meta.st.format.metadata_file));

  const renderList = () => {
    clear(list);
    rows = new Map();
    const shown = files.map((f) => f.name);
    const metaName = meta?.st.format.metadata_file;
    if (metaName && !shown.includes(metaName)) shown.push(metaName);
    for (const n of shown) rows.set(n, { bar: progressBar(0, n), msg: h('div', { class: 'file-msg' }) });
    const sizeOf = (n: string) => {
      const f = files.find((x) => x.name === n);
      return f ? `${(f.size / 1024).toFixed(1)} KiB` : 'from the form';
    };
    const roleOf = (n: string): string => {
      if (!meta) return '';
      if (n === meta.st.format.metadata_file || n === meta.st.source?.name)
        return n === meta.st.format.metadata_file && n === meta.st.source?.name ? 'metadata' : n === meta.st.format.metadata_file ? 'metadata (from the form)' : `metadata: sent as ${meta.st.format.metadata_file}`;
      return '';
    };
    if (files.length)
      list.append(h('table', { class: 'data' },
        h('thead', {}, h('tr', {}, ['File', 'Size', 'Role', 'Progress / messages'].map((c) => h('th', { scope: 'col' }, c)))),
        h('tbody', {}, shown.map((n) => h('tr', { 'data-file': n },
          h('td', {}, n), h('td', {}, sizeOf(n)), h('td', { class: 'muted' }, roleOf(n)),
          h('td', {}, rows.get(n)?.bar ?? null, rows.get(n)?.msg ?? null))))));
    submit.disabled = files.length === 0 || meta === null;
  };

  const renderMeta = () => {
    clear(metaHost);
    clear(notesBox);
    if (meta) metaHost.append(meta.fs.el);
    if (notes.length) notesBox.append(h('div', { class: 'note' }, h('ul', {}, notes.map((n) => h('li', {}, n)))));
  };

  /** Detect the metadata among the files (reading the JSON ones) and (re)build the form. */
  const syncMeta = async () => {
    const my = ++seq;
    const jsons = await Promise.all(files.filter((f) => /\.json$/i.test(f.name) && f.size < 4 * 1024 * 1024)
      .map(async (f) => ({ name: f.name, text: await f.text() })));
    if (my !== seq || formats.length === 0) return;
    const { found, notes: n } = findMetadata(formats, jsons);
    notes = n;
    const current = meta?.fs.read();
    let format: FormatDesc | null;
    if (found) {
      kindRow.hidden = true;
      format = found.format;
      if (!current || current.source?.name !== found.name || current.format.name !== format.name) {
        meta = null;
        const st = initialState(format, names(), { name: found.name, doc: found.doc });
        meta = { st, fs: metaFieldset(st, names()) };
        if (found.name !== format.metadata_file)
          notes.unshift(`${found.name} describes the recording (${format.title}): the form below is filled from it; it is sent as ${format.metadata_file}`);
      } else {
        meta = { st: current, fs: metaFieldset(current, names()) };
      }
    } else {
      kindRow.hidden = files.length === 0;
      const guessed = guessFormat(formats, names());
      format = (kindTouched ? formats.find((f) => f.name === kindSel.value) : null) ?? guessed;
      if (format) kindSel.value = format.name;
      if (!format) meta = null;
      else if (current && current.format.name === format.name && !current.source) {
        // keep what was typed; guess roles for files that came in since
        const fresh = initialState(format, names(), null);
        const roles = { ...fresh.roles };
        for (const [k, v] of Object.entries(current.roles)) if (v && names().includes(v)) roles[k] = v;
        const st = { ...current, roles };
        meta = { st, fs: metaFieldset(st, names()) };
      } else {
        const st = initialState(format, names(), null);
        meta = { st, fs: metaFieldset(st, names()) };
      }
    }
    renderMeta();
    renderList();
  };
  kindSel.addEventListener('change', () => { kindTouched = true; meta = null; void syncMeta(); });

  const addFiles = (fl: FileList | File[]) => {
    const byName = new Map(files.map((f) => [f.name, f]));
    for (const f of Array.from(fl)) if (!IGNORED.test(f.name)) byName.set(f.name, f);
    files = [...byName.values()].sort((a, b) => a.name.localeCompare(b.name));
    const dir = (Array.from(fl)[0] as (File & { webkitRelativePath?: string }) | undefined)?.webkitRelativePath?.split('/')[0];
    if (dir && !nameIn.value) nameIn.value = dir;
    clear(general);
    renderList();
    void syncMeta();
  };
  fileInput.addEventListener('change', () => fileInput.files && addFiles(fileInput.files));
  dirInput.addEventListener('change', () => dirInput.files && addFiles(dirInput.files));

  const drop = h('div', { class: 'dropzone', id: 'dropzone' },
    h('p', { id: 'dropzone-help' }, 'Drop the files of a recording here (with its metadata file, if it has one), or'),
    h('div', { class: 'row' },
      h('button', { type: 'button', onclick: () => fileInput.click() }, 'Choose files…'),
      h('button', { type: 'button', onclick: () => dirInput.click() }, 'Choose a folder…'),
      h('button', { type: 'button', class: 'secondary', onclick: () => { files = []; meta = null; notes = []; kindTouched = false; clear(general); renderMeta(); renderList(); kindRow.hidden = true; } }, 'Clear')),
    fileInput, dirInput);
  drop.addEventListener('dragover', (e) => { e.preventDefault(); drop.classList.add('over'); });
  drop.addEventListener('dragleave', () => drop.classList.remove('over'));
  drop.addEventListener('drop', (e) => {
    e.preventDefault();
    drop.classList.remove('over');
    if (e.dataTransfer?.files) addFiles(e.dataTransfer.files);
  });

  const showDetails = (details: ErrorDetail[], message: string) => {
    const unmatched: ErrorDetail[] = [];
    const metaName = meta?.st.format.metadata_file;
    for (const det of details) {
      const where = det.file ? [...rows.keys()].find((n) => n === det.file || det.file?.endsWith('/' + n)) : undefined;
      const text = [det.line != null ? `line ${det.line}` : null, det.epoch != null ? `epoch ${det.epoch}` : null, det.field ? `field ${det.field}` : null].filter(Boolean).join(', ')
        + (det.line != null || det.epoch != null || det.field ? ': ' : '') + det.message;
      if (meta && where === metaName) {
        const input = inputOfDetail(meta.st.format, det.field);
        if (input) meta.fs.showError(input, text);
      }
      const row = where ? rows.get(where) : undefined;
      if (row && where) {
        row.msg.append(h('div', { class: 'error-line', role: 'alert' }, text));
        document.querySelector(`tr[data-file="${CSS.escape(where)}"]`)?.classList.add('has-error');
      } else unmatched.push(det);
    }
    general.append(errorBox(message, unmatched));
  };

  const form = h('form', { id: 'upload-form', novalidate: true },
    drop, list, notesBox, kindRow, metaHost,
    h('div', { class: 'grid3' },
      h('div', { class: 'field' }, h('label', { for: 'rec-name' }, 'Name'), nameIn),
      h('div', { class: 'field' }, h('label', { for: 'rec-tags' }, 'Tags'), tagsIn)),
    h('div', { class: 'row' }, submit), overall, general);
  form.addEventListener('submit', async (e) => {
    e.preventDefault();
    clear(general);
    clear(overall);
    if (!meta) return;
    clearErrors(meta.fs);
    meta.st = meta.fs.read();
    renderList();
    const { doc, problems } = documentOf(meta.fs);
    if (problems.length) {
      general.append(errorBox(`${meta.st.format.metadata_file}: some inputs cannot be read:`, problems.map((p) => ({ file: null, line: null, epoch: null, field: null, message: p }))));
      return;
    }
    const fmt = meta.st.format;
    const src = meta.st.source;
    const original = src && src.name === fmt.metadata_file && deepEqual(doc, src.doc) ? files.find((f) => f.name === src.name) : undefined;
    const metaFile = original ?? new File([JSON.stringify(doc, null, 2) + '\n'], fmt.metadata_file, { type: 'application/json' });
    const sendFiles = [...dataFiles(), metaFile];
    submit.disabled = true;
    const up = uploadRecording({ files: sendFiles, name: nameIn.value.trim() || undefined, tags: tagsIn.value.trim() || undefined }, (per, all) => {
      per.forEach((p, i) => {
        const n = sendFiles[i]?.name ?? '';
        const r = rows.get(n);
        if (r) { const nb = progressBar(p, n); r.bar.replaceWith(nb); r.bar = nb; }
      });
      clear(overall);
      overall.append(progressBar(all, 'upload'));
    });
    try {
      const { status, recording } = await up.promise;
      clear(overall);
      overall.append(h('p', { class: 'ok', role: 'status' }, status === 200 ? 'This bundle was uploaded before: ' : 'Uploaded: ',
        h('a', { href: `#/recordings/${recording.id}` }, recording.name), status === 200 ? '' : ' (processing queued)'));
      location.hash = `#/recordings/${recording.id}`;
    } catch (err) {
      const body = errorOf(err);
      showDetails(body.details, err instanceof ApiError && err.status === 413 ? body.message : `Upload rejected: ${body.message}`);
      submit.disabled = false;
    }
  });

  root.append(h('h1', {}, 'Upload a recording'), form);
  api.formats().then((r) => {
    formats = r.items.map((f: FormatInfo) => f as FormatDesc);
    clear(kindSel);
    for (const f of formats) kindSel.append(h('option', { value: f.name }, `${f.title} (${f.metadata_file})`));
    const help = root.querySelector('#dropzone-help');
    if (help) help.textContent = `Drop the files of a recording here (${formats.map((f) => `${f.title}: ${f.metadata_file} and ${f.roles.filter((x) => x.required).map((x) => x.key.replace(/_file$/, '')).join(', ')}`).join('; ')}; without the metadata file the form below describes them), or`;
    if (files.length) void syncMeta();
  }).catch((err: unknown) => {
    general.append(errorBox(`The recording formats could not be loaded: ${errorOf(err).message}`));
  });
}
