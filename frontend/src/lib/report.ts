/**
 * Pure shaping of a recording's processing report (fusion's report dict) for the recording
 * page: its caveats, the time base of an IMU log, and the calibration rows of either kind.
 */
import type { Json } from '../api/types';

type Obj = Record<string, Json>;
const obj = (v: Json | undefined): Obj => (v && typeof v === 'object' && !Array.isArray(v) ? (v as Obj) : {});
const num = (v: Json | undefined, d = 3): string => (typeof v === 'number' && Number.isFinite(v) ? v.toFixed(d) : '–');
const strs = (v: Json | undefined): string[] => (Array.isArray(v) ? v.filter((x): x is string => typeof x === 'string') : []);

/** What the processing says about its own limits: report notes, calibration notes, timing. */
export function reportNotes(report: Json | undefined): string[] {
  const r = obj(report);
  const sync = obj(r.sync);
  const out = [...strs(r.notes), ...strs(obj(r.calibration).notes)];
  if (typeof sync.timing_note === 'string') out.push(sync.timing_note);
  return [...new Set(out)];
}

/** Is this the report of a timestamped IMU log (tick -> GPS time), not a DAQ run? */
export function isImuLogReport(report: Json | undefined): boolean {
  const m = obj(report).sync;
  return typeof obj(m).method === 'string' && 'residual_offset_s' in obj(m);
}

/** Time-base rows of an IMU log: mapping, delay, residual offset and its estimates. */
export function imuLogSyncRows(report: Json | undefined): [string, string][] {
  const s = obj(obj(report).sync);
  const rows: [string, string][] = [
    ['time base', s.method === 'tag' ? 'RTKLIB .tag of the IMU log' : 'constant offset'],
    ['clock rate error (tag fit)', `${num(s.rate_ppm, 2)} ppm`],
    ['logger delay (given)', `${num(s.logger_delay_s, 3)} s`],
    ['residual offset (added to the IMU times)', `${num(s.residual_offset_s, 3)} s (${typeof s.residual_offset_source === 'string' ? s.residual_offset_source : '–'})`],
    ['total IMU latency', `${num(s.total_latency_s, 3)} s`],
  ];
  for (const [k, v] of Object.entries(obj(s.time_offset_estimates))) {
    const e = obj(v);
    if ('offset_s' in e)
      rows.push([`offset estimate vs the GPS course from ${k}`, `${num(e.offset_s, 3)} s ± ${num(e.sigma_quoted_s ?? e.sigma_s, 3)} s (peak correlation ${num(e.peak_correlation, 4)})`]);
    else if (typeof e.error === 'string') rows.push([`offset estimate vs the GPS course from ${k}`, e.error]);
  }
  if (typeof s.tag_start_gpst === 'string') rows.push(['log start (GPST)', s.tag_start_gpst]);
  return rows;
}

/** Calibration rows: DAQ turn-on k0 (volts) or IMU-log rest biases (mg, deg/s), slopes, mounting. */
export function calibrationRows(cal: Json | undefined): [string, string][] {
  const c = obj(cal);
  const rows: [string, string][] = [];
  for (const [ax, v] of Object.entries(obj(c.accelerometer))) {
    const a = obj(v);
    rows.push([`accelerometer ${ax}`, 'k0_turn_on_V' in a
      ? `k0 turn-on ${num(a.k0_turn_on_V, 5)} V (file ${num(a.k0_file_V, 5)} V, Δ ${num(a.bias_vs_file_mg, 2)} mg)`
      : `rest offset ${num(a.bias_mg, 2)} mg (bias and tilt), rest noise ${num(a.rest_residual_std_mg, 2)} mg`]);
  }
  for (const [ax, v] of Object.entries(obj(c.gyroscope))) {
    const g = obj(v);
    rows.push([`gyroscope ${ax}`, 'k0_turn_on_V' in g
      ? `k0 turn-on ${num(g.k0_turn_on_V, 5)} V (file ${num(g.k0_file_V, 5)} V, Δ ${num(g.bias_vs_file_deg_s, 4)} deg/s)`
      : `bias ${num(g.bias_deg_s, 4)} deg/s, rest noise ${num(g.rest_residual_std_deg_s, 3)} deg/s`]);
  }
  const rest = obj(c.rest);
  rows.push(['rest phase', `${num(rest.duration_s, 1)} s (samples ${rest.start_idx ?? '–'}…${rest.end_idx ?? '–'})`]);
  const pc = obj(c.pitch_compensation);
  if (typeof pc.method === 'string')
    rows.push(['slopes', pc.method === 'attitude'
      ? `levelled with roll/pitch from the gyros (τ ${num(pc.tau_s, 0)} s): pitch up to ${num(pc.pitch_max_deg, 1)} deg, roll up to ${num(pc.roll_max_deg, 1)} deg${pc.grade_causal ? ', causal references' : ''}`
      : `g sin(grade) removed from f_x (grade RMS ${num(pc.grade_rms_deg, 2)} deg)`]);
  const mc = obj(c.mounting_check);
  if ('residual_yaw_deg' in mc)
    rows.push(['mounting check (yaw)', typeof mc.residual_yaw_deg === 'number'
      ? `${num(mc.residual_yaw_deg, 2)} ± ${num(mc.residual_yaw_sd_deg, 2)} deg${mc.significant ? ' — check the mounting' : ' (fine)'}`
      : 'not enough straight driving to check']);
  return rows;
}

const int = (v: Json | undefined): string => (typeof v === 'number' && Number.isFinite(v) ? String(Math.round(v)) : '–');

/** One GPS solution's quality as labelled rows with units (not raw keys). */
export function gpsQualityRows(info: Json | undefined, t0_gps_s: number): [string, string][] {
  const g = obj(info);
  const n = typeof g.epochs === 'number' ? g.epochs : null;
  const share = (v: Json | undefined) => (typeof v === 'number' && n ? `${int(v)} (${((100 * v) / n).toFixed(1)} %)` : int(v));
  const rows: [string, string][] = [];
  rows.push(['epochs', `${int(g.epochs)}${typeof g.nominal_interval_s === 'number' ? ` every ${num(g.nominal_interval_s, 2)} s` : ''}`]);
  if (typeof g.start_t_gps_s === 'number' && typeof g.end_t_gps_s === 'number')
    rows.push(['span (t − t₀)', `${num(g.start_t_gps_s - t0_gps_s, 1)} … ${num(g.end_t_gps_s - t0_gps_s, 1)} s`]);
  rows.push(['fixed / float / other epochs', `${share(g.n_fixed)} / ${share(g.n_float)} / ${share(g.n_other)}`]);
  if (typeof g.two_antennas === 'boolean')
    rows.push(['heading', g.two_antennas ? `from the two-antenna baseline (${int(g.n_heading)} epochs)` : 'single antenna: no baseline heading (course over ground from the velocities)']);
  const outs = Array.isArray(g.outages) ? g.outages : [];
  rows.push(['outages', outs.length ? `${outs.length}: ` + outs.slice(0, 8).map((o) => (Array.isArray(o) && typeof o[0] === 'number' && typeof o[1] === 'number' ? `${num(o[0] - t0_gps_s, 1)} s for ${num(o[1] - o[0], 1)} s` : '?')).join(', ') + (outs.length > 8 ? ', …' : '') : 'none']);
  if (typeof g.velocity_method === 'string') rows.push(['velocities', g.velocity_method.replace(/_/g, ' ')]);
  if (typeof g.nominal_baseline_m === 'number') {
    rows.push(['nominal antenna baseline', `${num(g.nominal_baseline_m, 3)} m`]);
    const mm = (v: Json | undefined) => (typeof v === 'number' ? `${(1000 * v).toFixed(1)} mm` : '–');
    rows.push(['baseline length error RMS / max (all epochs)', `${mm(g.baseline_error_rms_m)} / ${mm(g.baseline_error_max_abs_m)}`]);
    rows.push(['baseline length error RMS / max (fixed epochs)', `${mm(g.baseline_error_fixed_rms_m)} / ${mm(g.baseline_error_fixed_max_abs_m)}`]);
  }
  return rows;
}
