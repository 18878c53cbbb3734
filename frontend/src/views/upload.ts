/**
 * Upload the files of a field run: drop them, choose files, or choose a folder. Without run.json a
 * short form builds one (sent as run_json). Per-file progress; the server's validation messages
 * are shown under the file they name.
 */
import { ApiError } from '../api/client';
import { uploadRecording } from '../api/upload';
import type { ErrorDetail } from '../api/types';
import { buildRunJson, RUN_FORM_DEFAULTS, type RunForm } from '../lib/runjson';
import { buildImulogJson, looksLikeImuLog } from '../lib/imulog';
import { clear, errorBox, h, progressBar } from '../ui/dom';
import { errorOf } from './common';
import { imulogFieldset } from './imulogform';

const IGNORED = /^(\.|thumbs\.db$|desktop\.ini$)/i;

function numberField(id: string, label: string, value: number, step: string, unit: string): HTMLElement {
  return h('div', { class: 'field' }, h('label', { for: id }, `${label} (${unit})`),
    h('input', { id, name: id, type: 'number', step, value: String(value), required: true }));
}

function readRunForm(form: HTMLElement): RunForm {
  const v = (id: string) => (form.querySelector<HTMLInputElement | HTMLSelectElement>(`#${id}`)?.value ?? '').trim();
  const n = (id: string) => (v(id) === '' ? Number.NaN : Number(v(id)));
  let marker = v('run-marker');
  if (/^\d{4}-\d{2}-\d{2}T\d{2}:\d{2}(:\d{2})?$/.test(marker)) marker = (marker.length === 16 ? marker + ':00' : marker) + 'Z';
  return {
    marker_utc: marker,
    base_lat_deg: n('run-lat'), base_lon_deg: n('run-lon'), base_h_m: n('run-h'),
    antenna_baseline_m: n('run-baseline'), antenna_1_to_2_azimuth_in_body_deg: n('run-azimuth'),
    sample_rate_hz: n('run-rate'), daq_encoding: v('run-encoding') as RunForm['daq_encoding'],
  };
}

export function uploadView(root: HTMLElement): void {
  let files: File[] = [];
  let rows: { bar: HTMLElement; msg: HTMLElement }[] = [];
  const fileInput = h('input', { type: 'file', id: 'file-input', multiple: true, class: 'visually-hidden' });
  const dirInput = h('input', { type: 'file', id: 'dir-input', multiple: true, class: 'visually-hidden' });
  dirInput.setAttribute('webkitdirectory', '');
  const list = h('div', { id: 'file-list' });
  const general = h('div', { id: 'upload-errors', 'aria-live': 'polite' });
  const overall = h('div', { id: 'upload-overall' });
  const d = RUN_FORM_DEFAULTS;
  const runForm = h('fieldset', { id: 'run-form', class: 'card', hidden: true },
    h('legend', {}, 'run.json is missing: describe the run'),
    h('div', { class: 'field' }, h('label', { for: 'run-marker' }, 'Marker time (UTC, whole second, e.g. 1998-05-14T09:58:45Z)'),
      h('input', { id: 'run-marker', type: 'text', placeholder: 'YYYY-MM-DDThh:mm:ssZ', required: true })),
    h('div', { class: 'grid3' },
      numberField('run-lat', 'Base latitude', d.base_lat_deg, 'any', 'deg'),
      numberField('run-lon', 'Base longitude', d.base_lon_deg, 'any', 'deg'),
      numberField('run-h', 'Base ellipsoidal height', d.base_h_m, 'any', 'm'),
      numberField('run-baseline', 'Antenna baseline', d.antenna_baseline_m, 'any', 'm'),
      numberField('run-azimuth', 'Antenna 1→2 azimuth in body', d.antenna_1_to_2_azimuth_in_body_deg, 'any', 'deg'),
      numberField('run-rate', 'DAQ sample rate', d.sample_rate_hz, 'any', 'Hz'),
      h('div', { class: 'field' }, h('label', { for: 'run-encoding' }, 'DAQ encoding'),
        h('select', { id: 'run-encoding' }, ['text', 'float32', 'float64'].map((e) => h('option', { value: e }, e))))),
    h('p', { class: 'muted' }, 'File roles are taken from the names: *.pos = GPS (…1/…2 = antenna, cp/pr = carrier phase/pseudorange), calibration*.json, daq*.'));
  const imulog = imulogFieldset();
  // without run.json / imulog.json: describe the files either as a DAQ run or as an IMU log
  const kindSel = h('select', { id: 'meta-kind' },
    h('option', { value: 'run' }, 'a DAQ run (builds run.json)'),
    h('option', { value: 'imulog' }, 'a timestamped IMU log + RTKLIB .pos (builds imulog.json)'));
  const kindRow = h('div', { class: 'field', id: 'meta-kind-row', hidden: true },
    h('label', { for: 'meta-kind' }, 'The files are'), kindSel);
  let kindTouched = false;
  const syncKind = () => {
    const names = files.map((f) => f.name);
    const hasMeta = names.includes('run.json') || names.includes('imulog.json');
    kindRow.hidden = files.length === 0 || hasMeta;
    if (!kindTouched) kindSel.value = looksLikeImuLog(names) ? 'imulog' : 'run';
    runForm.hidden = kindRow.hidden || kindSel.value !== 'run';
    imulog.el.hidden = kindRow.hidden || kindSel.value !== 'imulog';
    imulog.setFiles(names);
  };
  kindSel.addEventListener('change', () => { kindTouched = true; syncKind(); });
  const nameIn = h('input', { id: 'rec-name', type: 'text', placeholder: 'default: the run folder name' });
  const tagsIn = h('input', { id: 'rec-tags', type: 'text', placeholder: 'comma separated' });
  const submit = h('button', { type: 'submit', id: 'upload-submit', disabled: true }, 'Upload');

  const renderList = () => {
    clear(list);
    rows = files.map((f) => ({ bar: progressBar(0, f.name), msg: h('div', { class: 'file-msg' }) }));
    if (files.length)
      list.append(h('table', { class: 'data' },
        h('thead', {}, h('tr', {}, ['File', 'Size', 'Progress / messages'].map((c) => h('th', { scope: 'col' }, c)))),
        h('tbody', {}, files.map((f, i) => h('tr', { 'data-file': f.name },
          h('td', {}, f.name), h('td', {}, `${(f.size / 1024).toFixed(1)} KiB`),
          h('td', {}, rows[i]?.bar ?? null, rows[i]?.msg ?? null))))));
    syncKind();
    submit.disabled = files.length === 0;
  };
  const addFiles = (fl: FileList | File[]) => {
    const byName = new Map(files.map((f) => [f.name, f]));
    for (const f of Array.from(fl)) if (!IGNORED.test(f.name)) byName.set(f.name, f);
    files = [...byName.values()].sort((a, b) => a.name.localeCompare(b.name));
    const dir = (Array.from(fl)[0] as (File & { webkitRelativePath?: string }) | undefined)?.webkitRelativePath?.split('/')[0];
    if (dir && !nameIn.value) nameIn.value = dir;
    clear(general);
    renderList();
  };
  fileInput.addEventListener('change', () => fileInput.files && addFiles(fileInput.files));
  dirInput.addEventListener('change', () => dirInput.files && addFiles(dirInput.files));

  const drop = h('div', { class: 'dropzone', id: 'dropzone' },
    h('p', {}, 'Drop the files of a field run here (run.json, the DAQ file, calibration.json, the .pos files; or an IMU log: imulog.json or the IMU .csv, its .tag and the RTKLIB .pos), or'),
    h('div', { class: 'row' },
      h('button', { type: 'button', onclick: () => fileInput.click() }, 'Choose files…'),
      h('button', { type: 'button', onclick: () => dirInput.click() }, 'Choose a folder…'),
      h('button', { type: 'button', class: 'secondary', onclick: () => { files = []; clear(general); renderList(); } }, 'Clear')),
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
    for (const det of details) {
      const i = det.file ? files.findIndex((f) => f.name === det.file || det.file?.endsWith('/' + f.name)) : -1;
      const row = rows[i];
      if (row) {
        row.msg.append(h('div', { class: 'error-line', role: 'alert' },
          [det.line != null ? `line ${det.line}` : null, det.epoch != null ? `epoch ${det.epoch}` : null, det.field ? `field ${det.field}` : null].filter(Boolean).join(', ') + (det.line != null || det.epoch != null || det.field ? ': ' : '') + det.message));
        document.querySelector(`tr[data-file="${CSS.escape(files[i]?.name ?? '')}"]`)?.classList.add('has-error');
      } else unmatched.push(det);
    }
    general.append(errorBox(message, unmatched));
  };

  const form = h('form', { id: 'upload-form', novalidate: true },
    drop, list, kindRow, runForm, imulog.el,
    h('div', { class: 'grid3' },
      h('div', { class: 'field' }, h('label', { for: 'rec-name' }, 'Name'), nameIn),
      h('div', { class: 'field' }, h('label', { for: 'rec-tags' }, 'Tags'), tagsIn)),
    h('div', { class: 'row' }, submit), overall, general);
  form.addEventListener('submit', async (e) => {
    e.preventDefault();
    clear(general);
    clear(overall);
    renderList();
    let runJson: string | undefined;
    let sendFiles = files;
    const names = files.map((f) => f.name);
    if (!names.includes('run.json') && !names.includes('imulog.json') && kindSel.value === 'imulog') {
      const { doc, problems } = buildImulogJson(imulog.read(), names);
      if (problems.length) {
        general.append(errorBox('The IMU log description is incomplete:', problems.map((p) => ({ file: null, line: null, epoch: null, field: null, message: p }))));
        return;
      }
      sendFiles = [...files, new File([JSON.stringify(doc, null, 2)], 'imulog.json', { type: 'application/json' })];
    } else if (!names.includes('run.json') && !names.includes('imulog.json')) {
      const { doc, problems } = buildRunJson(files.map((f) => f.name), readRunForm(runForm));
      if (problems.length) {
        general.append(errorBox('The run description is incomplete:', problems.map((p) => ({ file: null, line: null, epoch: null, field: null, message: p }))));
        return;
      }
      runJson = JSON.stringify(doc);
    }
    submit.disabled = true;
    const up = uploadRecording({ files: sendFiles, runJson, name: nameIn.value.trim() || undefined, tags: tagsIn.value.trim() || undefined }, (per, all) => {
      per.forEach((p, i) => { const r = rows[i]; if (r) { const nb = progressBar(p, files[i]?.name ?? ''); r.bar.replaceWith(nb); r.bar = nb; } });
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

  root.append(h('h1', {}, 'Upload a field run'), form);
}
