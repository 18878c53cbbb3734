/** The "IMU log" form of the upload page: describes a timestamped IMU CSV + RTKLIB .pos (imulog.json). */
import {
  asPitchCompensation, guessImulogFiles, IMULOG_COLUMNS, IMULOG_FORM_DEFAULTS, parseResidualOffset,
  PITCH_COMPENSATIONS,
  type ImulogForm, type Triple,
} from '../lib/imulog';
import { clear, h } from '../ui/dom';

export interface ImulogFieldset {
  el: HTMLFieldSetElement;
  /** Refresh the file choices (and guesses) for these file names. */
  setFiles: (names: string[]) => void;
  read: () => ImulogForm;
}

const num = (el: HTMLInputElement | null | undefined) => (el && el.value.trim() !== '' ? Number(el.value) : Number.NaN);

function triple(idPrefix: string, labels: [string, string, string], unit: string, v: Triple): HTMLElement {
  return h('div', { class: 'imulog-rot' }, labels.map((l, i) => h('div', { class: 'field' },
    h('label', { for: `${idPrefix}-${i}` }, `${l} (${unit})`),
    h('input', { id: `${idPrefix}-${i}`, type: 'number', step: 'any', value: String(v[i]) }))));
}

export function imulogFieldset(): ImulogFieldset {
  const d = IMULOG_FORM_DEFAULTS;
  const imuSel = h('select', { id: 'imulog-imu' });
  const posSel = h('select', { id: 'imulog-pos' });
  const tagSel = h('select', { id: 'imulog-tag' });
  const srcSel = h('select', { id: 'imulog-time-source' },
    h('option', { value: 'tag' }, 'RTKLIB .tag of the IMU log'), h('option', { value: 'offset' }, 'fixed offset: GPS time of tick 0'));
  const offsetIn = h('input', { id: 'imulog-time-offset', type: 'number', step: 'any', placeholder: 't_gps_s of tick 0' });
  const tagField = h('div', { class: 'field' }, h('label', { for: 'imulog-tag' }, 'Tag file'), tagSel);
  const offField = h('div', { class: 'field', hidden: true }, h('label', { for: 'imulog-time-offset' }, 'time_offset_s (GPS s)'), offsetIn);
  srcSel.addEventListener('change', () => { tagField.hidden = srcSel.value !== 'tag'; offField.hidden = srcSel.value === 'tag'; });
  const cols = IMULOG_COLUMNS.map((k) => h('div', { class: 'field' }, h('label', { for: `imulog-col-${k}` }, `${k} column`),
    h('input', { id: `imulog-col-${k}`, type: 'number', step: '1', min: '0', value: String(d.columns[k]) })));
  const accSel = h('select', { id: 'imulog-acc-unit' }, [['g', 'g'], ['m_s2', 'm/s²']].map(([v, l]) => h('option', { value: v, selected: v === d.acc_unit }, l)));
  const gyroSel = h('select', { id: 'imulog-gyro-unit' }, [['deg_s', 'deg/s'], ['rad_s', 'rad/s']].map(([v, l]) => h('option', { value: v, selected: v === d.gyro_unit }, l)));
  const pitchSel = h('select', { id: 'imulog-pitch' }, PITCH_COMPENSATIONS.map(([v, l]) => h('option', { value: v, selected: v === d.pitch_compensation }, l)));
  const rotHost = h('div', { id: 'imulog-rotations' });
  let rotSeq = 0;
  const addRot = (v: Triple) => {
    const n = ++rotSeq;
    const row = h('div', { class: 'imulog-rot rot-row' },
      triple(`imulog-rot${n}`, ['roll', 'pitch', 'yaw'], 'deg', v),
      h('button', { type: 'button', class: 'secondary small', onclick: () => row.remove() }, 'Remove'));
    rotHost.append(row);
  };
  d.mounting_rpy_deg.forEach(addRot);
  const delayIn = h('input', { id: 'imulog-delay', type: 'number', step: 'any', value: String(d.logger_delay_s) });
  const residIn = h('input', { id: 'imulog-residual', type: 'text', value: String(d.residual_offset) });

  const el = h('fieldset', { id: 'imulog-form', class: 'card', hidden: true },
    h('legend', {}, 'IMU log: describe the timestamped IMU CSV and its RTKLIB solution (sent as imulog.json)'),
    h('div', { class: 'grid3' },
      h('div', { class: 'field' }, h('label', { for: 'imulog-imu' }, 'IMU log (CSV)'), imuSel),
      h('div', { class: 'field' }, h('label', { for: 'imulog-pos' }, 'RTKLIB solution (.pos)'), posSel),
      h('div', { class: 'field' }, h('label', { for: 'imulog-time-source' }, 'Time base'), srcSel),
      tagField, offField),
    h('h3', {}, 'Columns (0-based index in each CSV line)'),
    h('div', { class: 'grid3' }, cols,
      h('div', { class: 'field' }, h('label', { for: 'imulog-acc-unit' }, 'accelerometer unit'), accSel),
      h('div', { class: 'field' }, h('label', { for: 'imulog-gyro-unit' }, 'gyro unit'), gyroSel)),
    h('h3', {}, 'Mounting rotations (IMU → body x forward, y right, z down; applied in this order)'),
    rotHost,
    h('div', { class: 'row' }, h('button', { type: 'button', class: 'secondary small', id: 'imulog-add-rot', onclick: () => addRot([0, 0, 0]) }, 'Add rotation')),
    h('h3', {}, 'Time and geometry'),
    h('div', { class: 'grid3' },
      h('div', { class: 'field' }, h('label', { for: 'imulog-delay' }, 'logger delay (s)'), delayIn,
        h('small', { class: 'muted' }, 'subtracted from the tag arrival times')),
      h('div', { class: 'field' }, h('label', { for: 'imulog-residual' }, 'residual offset (s or "estimate")'), residIn,
        h('small', { class: 'muted' }, 'estimate: gyro z vs GPS course rate; a number is added to the IMU times')),
      h('div', { class: 'field' }, h('label', { for: 'imulog-pitch' }, 'pitch compensation'), pitchSel)),
    h('div', { class: 'field' }, h('span', { class: 'label' }, 'Lever arm of the IMU (body frame)'),
      triple('imulog-lever-imu', ['x', 'y', 'z'], 'm', d.lever_arm_imu_m)),
    h('div', { class: 'field' }, h('span', { class: 'label' }, 'Lever arm of the antenna (body frame)'),
      triple('imulog-lever-ant', ['x', 'y', 'z'], 'm', d.lever_arm_antenna_m)));

  const fill = (sel: HTMLSelectElement, names: string[], chosen: string | null, none?: string) => {
    const keep = sel.value && names.includes(sel.value) ? sel.value : chosen;
    clear(sel);
    if (none !== undefined) sel.append(h('option', { value: '' }, none));
    for (const n of names) sel.append(h('option', { value: n, selected: n === keep }, n));
  };
  const setFiles = (names: string[]) => {
    const g = guessImulogFiles(names);
    fill(imuSel, names.filter((n) => /\.csv$/i.test(n)), g.imu_file);
    fill(posSel, names.filter((n) => /\.pos$/i.test(n)), g.pos_file);
    fill(tagSel, names.filter((n) => /\.tag$/i.test(n)), g.tag_file, '(none)');
    if (!g.tag_file && names.every((n) => !/\.tag$/i.test(n))) { srcSel.value = 'offset'; srcSel.dispatchEvent(new Event('change')); }
  };
  const q = (id: string) => el.querySelector<HTMLInputElement>(`#${id}`);
  const tri = (p: string): Triple => [num(q(`${p}-0`)), num(q(`${p}-1`)), num(q(`${p}-2`))];
  const read = (): ImulogForm => ({
    imu_file: imuSel.value,
    pos_file: posSel.value,
    time_source: srcSel.value === 'offset' ? 'offset' : 'tag',
    tag_file: tagSel.value,
    time_offset_s: num(offsetIn),
    columns: Object.fromEntries(IMULOG_COLUMNS.map((k) => [k, num(q(`imulog-col-${k}`))])) as ImulogForm['columns'],
    acc_unit: accSel.value === 'm_s2' ? 'm_s2' : 'g',
    gyro_unit: gyroSel.value === 'rad_s' ? 'rad_s' : 'deg_s',
    mounting_rpy_deg: Array.from(rotHost.querySelectorAll<HTMLElement>('.rot-row')).map((row) => {
      const ins = row.querySelectorAll<HTMLInputElement>('input');
      return [num(ins[0]), num(ins[1]), num(ins[2])] as Triple;
    }),
    logger_delay_s: num(delayIn),
    residual_offset: parseResidualOffset(residIn.value),
    lever_arm_imu_m: tri('imulog-lever-imu'),
    lever_arm_antenna_m: tri('imulog-lever-ant'),
    pitch_compensation: asPitchCompensation(pitchSel.value),
  });
  return { el, setFiles, read };
}
