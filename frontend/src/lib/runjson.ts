/** Build a run.json ("field-run/1") from the chosen files and a short form, when it is missing. */

export interface RunForm {
  marker_utc: string;
  base_lat_deg: number;
  base_lon_deg: number;
  base_h_m: number;
  antenna_baseline_m: number;
  antenna_1_to_2_azimuth_in_body_deg: number;
  sample_rate_hz: number;
  daq_encoding: 'text' | 'float32' | 'float64';
}

/** The paper's set-up as form defaults (Theresienwiese, 1998-05-14, 25 Hz, 1.40 m baseline). */
export const RUN_FORM_DEFAULTS: RunForm = {
  marker_utc: '',
  base_lat_deg: 48.1316,
  base_lon_deg: 11.5497,
  base_h_m: 567.0,
  antenna_baseline_m: 1.4,
  antenna_1_to_2_azimuth_in_body_deg: 0,
  sample_rate_hz: 25,
  daq_encoding: 'text',
};

type Kind = 'carrier_phase' | 'pseudorange';

function kindOf(name: string): Kind {
  return /(^|[^a-z])(pr|pseudo|code|dgps_pr)/i.test(name.replace(/\.pos$/i, '')) ? 'pseudorange' : 'carrier_phase';
}

function antennaOf(name: string): 1 | 2 {
  const m = name.replace(/\.pos$/i, '').match(/(?:rover|ant|antenna|r)[_-]?([12])/i) ?? name.match(/([12])/);
  return m && m[1] === '2' ? 2 : 1;
}

export interface GuessedFiles {
  daq_file: string | null;
  calibration_file: string | null;
  gps_files: Partial<Record<Kind, { antenna_1?: string; antenna_2?: string }>>;
  problems: string[];
}

/** Assign roles to file names: *.pos -> GPS (kind and antenna from the name), calibration*.json, the DAQ file. */
export function guessFiles(names: ReadonlyArray<string>): GuessedFiles {
  const out: GuessedFiles = { daq_file: null, calibration_file: null, gps_files: {}, problems: [] };
  for (const n of names) {
    const lower = n.toLowerCase();
    if (lower.endsWith('.pos')) {
      const k = kindOf(n);
      const a = antennaOf(n);
      const slot = (out.gps_files[k] ??= {});
      const key = a === 1 ? 'antenna_1' : 'antenna_2';
      if (slot[key]) out.problems.push(`${n}: ${k} ${key} is already ${slot[key]}`);
      else slot[key] = n;
    } else if (lower.endsWith('.json') && lower.includes('calib')) {
      out.calibration_file = n;
    } else if (/^(daq|isa|imu)/.test(lower) || /\.(txt|dat|bin|f32|f64)$/.test(lower)) {
      if (lower.startsWith('truth')) continue;
      if (!out.daq_file || /^daq/.test(lower)) out.daq_file = n;
    }
  }
  if (!out.daq_file) out.problems.push('no DAQ file (daq*.txt / *.bin) among the files');
  if (!out.calibration_file) out.problems.push('no calibration*.json among the files');
  if (Object.keys(out.gps_files).length === 0) out.problems.push('no .pos file among the files');
  return out;
}

export function buildRunJson(names: ReadonlyArray<string>, f: RunForm): { doc: Record<string, unknown>; problems: string[] } {
  const g = guessFiles(names);
  const problems = [...g.problems];
  if (!/^\d{4}-\d{2}-\d{2}T\d{2}:\d{2}:\d{2}Z$/.test(f.marker_utc))
    problems.push('marker UTC: expected YYYY-MM-DDThh:mm:ssZ (whole second, UTC)');
  for (const [k, v] of Object.entries(f)) if (typeof v === 'number' && !Number.isFinite(v)) problems.push(`${k}: not a number`);
  if (!(f.sample_rate_hz > 0)) problems.push('sample_rate_hz: must be > 0');
  if (!(f.antenna_baseline_m > 0)) problems.push('antenna_baseline_m: must be > 0');
  const doc = {
    format: 'field-run/1',
    sample_rate_hz: f.sample_rate_hz,
    daq_file: g.daq_file,
    daq_encoding: f.daq_encoding,
    daq_channels: ['acc_x', 'acc_y', 'acc_z', 'gyro_x', 'gyro_y', 'gyro_z', 'temperature', 'time_reference'],
    calibration_file: g.calibration_file,
    gps_files: g.gps_files,
    marker_utc: f.marker_utc,
    base_llh: [f.base_lat_deg, f.base_lon_deg, f.base_h_m],
    antenna_baseline_m: f.antenna_baseline_m,
    antenna_1_to_2_azimuth_in_body_deg: f.antenna_1_to_2_azimuth_in_body_deg,
    imu_at_baseline_centre: true,
  };
  return { doc, problems };
}
