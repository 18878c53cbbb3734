/**
 * Build an imulog.json ("imu-log/1", docs/real-data.md) for a timestamped IMU log (CSV) with an
 * RTKLIB .pos solution, when the dropped files hold neither run.json nor imulog.json. Pure.
 */

export const IMULOG_COLUMNS = ['ax', 'ay', 'az', 'gx', 'gy', 'gz', 'tick_ms'] as const;
export type ImulogColumn = (typeof IMULOG_COLUMNS)[number];

export type Triple = [number, number, number];

export interface ImulogForm {
  imu_file: string;
  pos_file: string;
  /** 'tag': the RTKLIB .tag of the IMU log gives the time; 'offset': time_offset_s does. */
  time_source: 'tag' | 'offset';
  tag_file: string;
  /** GPS time (t_gps_s) of tick 0, with time_source 'offset'. */
  time_offset_s: number;
  columns: Record<ImulogColumn, number>;
  acc_unit: 'g' | 'm_s2';
  gyro_unit: 'deg_s' | 'rad_s';
  /** Rotations [roll, pitch, yaw] in deg, applied in this order (nominal mounting, then misalignment). */
  mounting_rpy_deg: Triple[];
  logger_delay_s: number;
  /** 'estimate' (gyro z vs GPS course rate) or seconds added to the IMU times. */
  residual_offset: 'estimate' | number;
  lever_arm_imu_m: Triple;
  lever_arm_antenna_m: Triple;
  /** How gravity on slopes is kept out of the horizontal specific force (fusion.sensors.slopes). */
  pitch_compensation: PitchCompensation;
}

export type PitchCompensation = 'attitude' | 'gps_grade' | 'none';

/** The choices of the upload form, the recommended one first. */
export const PITCH_COMPENSATIONS: readonly (readonly [PitchCompensation, string])[] = [
  ['attitude', 'roll and pitch from the gyros, held to the road grade'],
  ['gps_grade', 'road grade from the RTK heights only'],
  ['none', 'none (level driving)'],
];

export function asPitchCompensation(v: string): PitchCompensation {
  const hit = PITCH_COMPENSATIONS.find(([k]) => k === v);
  return hit ? hit[0] : 'attitude';
}

export const IMULOG_FORM_DEFAULTS: ImulogForm = {
  imu_file: '',
  pos_file: '',
  time_source: 'tag',
  tag_file: '',
  time_offset_s: Number.NaN,
  columns: { ax: 0, ay: 1, az: 2, gx: 3, gy: 4, gz: 5, tick_ms: 6 },
  acc_unit: 'g',
  gyro_unit: 'deg_s',
  mounting_rpy_deg: [[0, 0, 0]],
  logger_delay_s: 0,
  residual_offset: 'estimate',
  lever_arm_imu_m: [0, 0, 0],
  lever_arm_antenna_m: [0, 0, 0],
  pitch_compensation: 'attitude',
};

const lower = (s: string) => s.toLowerCase();

/** The IMU CSV, the .pos and the IMU log's .tag among the file names (truth.csv and GNSS tags left out). */
export function guessImulogFiles(names: ReadonlyArray<string>): { imu_file: string | null; pos_file: string | null; tag_file: string | null } {
  const csvs = names.filter((n) => lower(n).endsWith('.csv') && !/^(truth|reference)/i.test(n));
  const imu = csvs.find((n) => /imu/i.test(n)) ?? csvs[0] ?? null;
  const pos = names.filter((n) => lower(n).endsWith('.pos'));
  const tags = names.filter((n) => lower(n).endsWith('.tag'));
  let tag: string | null = null;
  if (imu) {
    const stem = imu.replace(/\.csv$/i, '');
    tag = tags.find((t) => t === `${imu}.tag`) ?? tags.find((t) => t.startsWith(stem) && !/ubx|gnss|gps/i.test(t)) ?? null;
  }
  return { imu_file: imu, pos_file: pos[0] ?? null, tag_file: tag };
}

/** Files that look like an IMU log bundle: a CSV and a .pos, but no run.json / imulog.json. */
export function looksLikeImuLog(names: ReadonlyArray<string>): boolean {
  if (names.includes('run.json') || names.includes('imulog.json')) return false;
  const g = guessImulogFiles(names);
  return g.imu_file !== null && g.pos_file !== null;
}

function finite(v: number): boolean {
  return typeof v === 'number' && Number.isFinite(v);
}

/** Form -> imulog.json document; problems name the key as the backend would (columns.gz, mounting_rpy_deg[1][2]). */
export function buildImulogJson(f: ImulogForm, names: ReadonlyArray<string>): { doc: Record<string, unknown>; problems: string[] } {
  const problems: string[] = [];
  const has = new Set(names);
  if (!f.imu_file) problems.push('imu_file: choose the IMU log (.csv)');
  else if (!has.has(f.imu_file)) problems.push(`imu_file: ${f.imu_file} is not among the files`);
  if (!f.pos_file) problems.push('pos_file: choose the RTKLIB solution (.pos)');
  else if (!has.has(f.pos_file)) problems.push(`pos_file: ${f.pos_file} is not among the files`);
  const seen = new Map<number, string>();
  for (const k of IMULOG_COLUMNS) {
    const v = f.columns[k];
    if (!Number.isInteger(v) || v < 0) problems.push(`columns.${k}: must be an integer >= 0, got ${String(v)}`);
    else if (seen.has(v)) problems.push(`columns.${k}: column ${v} is also ${seen.get(v)}`);
    else seen.set(v, k);
  }
  f.mounting_rpy_deg.forEach((r, i) => r.forEach((a, j) => {
    if (!finite(a) || Math.abs(a) > 360) problems.push(`mounting_rpy_deg[${i}][${j}]: must be a number in [-360, 360] deg`);
  }));
  if (!finite(f.logger_delay_s) || Math.abs(f.logger_delay_s) > 10) problems.push('logger_delay_s: must be a number in [-10, 10] s');
  if (f.residual_offset !== 'estimate' && (!finite(f.residual_offset) || Math.abs(f.residual_offset) > 10))
    problems.push("residual_offset: 'estimate' or a number in [-10, 10] s");
  for (const k of ['lever_arm_imu_m', 'lever_arm_antenna_m'] as const)
    f[k].forEach((a, j) => { if (!finite(a) || Math.abs(a) > 100) problems.push(`${k}[${j}]: must be a number in [-100, 100] m`); });
  const doc: Record<string, unknown> = {
    format: 'imu-log/1',
    imu_file: f.imu_file,
    pos_file: f.pos_file,
  };
  if (f.time_source === 'tag') {
    if (!f.tag_file) problems.push('tag_file: choose the .tag of the IMU log, or give time_offset_s');
    else if (!has.has(f.tag_file)) problems.push(`tag_file: ${f.tag_file} is not among the files`);
    doc.tag_file = f.tag_file;
  } else {
    if (!finite(f.time_offset_s) || f.time_offset_s < 0) problems.push('time_offset_s: the GPS time (s) of tick 0, a number >= 0');
    doc.time_offset_s = f.time_offset_s;
  }
  doc.columns = { ...f.columns };
  doc.acc_unit = f.acc_unit;
  doc.gyro_unit = f.gyro_unit;
  doc.mounting_rpy_deg = f.mounting_rpy_deg.map((r) => [...r]);
  doc.logger_delay_s = f.logger_delay_s;
  doc.residual_offset = f.residual_offset;
  doc.lever_arm_imu_m = [...f.lever_arm_imu_m];
  doc.lever_arm_antenna_m = [...f.lever_arm_antenna_m];
  doc.pitch_compensation = f.pitch_compensation;
  return { doc, problems };
}

/** "estimate" or a number of seconds from the form's text. */
export function parseResidualOffset(s: string): 'estimate' | number {
  const t = s.trim();
  if (t === '' || /^est/i.test(t)) return 'estimate';
  return Number(t);
}
