/**
 * Plot builders for one solution: the paper's Fig. 10/14 (x/y trajectory), Fig. 12 (north(t),
 * east(t)), heading, Fig. 13 (sigma evolution), innovations with +-3 sigma, error vs reference.
 * Pure functions: API columns in, Plotly traces + layout out.
 */
import type { Data } from 'plotly.js';
import { axis, baseLayout, ROLE_COLORS, TIME_AXIS_TITLE } from './theme';
import { bandTraces, col, cursorTrace, glTrace } from './traces';
import type { Columns, PlotSpec, ThemeName } from './types';
import { errorStats, fmt, gapAtWraps, hasFinite, relTime } from './util';

export interface SolutionData {
  /** Solution series, one row per IMU sample (t_gps_s, ins_*, fused_*, sd_*, ref_*, err_*). */
  series: Columns;
  /** GPS epochs of the aiding solution (t_gps_s, north_m, east_m, ant1_*, ant2_*, heading_deg). */
  gps: Columns | null;
  /** One row per update (t_gps_s, innov_*, sd_innov_*, nis). */
  innovations: Columns | null;
  /** Time origin (GPS s) of the shared time axis. */
  t0_gps_s: number;
  /** config.model of the solution ("paper_lkf" | "augmented"); labels only. */
  model?: string;
}

/** Colour of the forward filter's trace when the solution is smoothed. */
export const FORWARD_COLOR = '#17becf';

/** True when the series hold the forward filter next to the smoothed estimate. */
export function isSmoothed(d: SolutionData): boolean {
  return ['forward_north_m', 'forward_east_m', 'forward_heading_deg'].some((k) => hasFinite(col(d.series, k)));
}

/** Two antennas give a heading from their baseline; a single antenna gives none of its own. */
export function hasTwoAntennas(gps: Columns | null | undefined): boolean {
  return hasFinite(col(gps, 'ant2_east_m'));
}

/** Legend name of the GPS heading: the antenna baseline, or the course over ground of one antenna. */
export function gpsHeadingLabel(gps: Columns | null | undefined): string {
  return hasTwoAntennas(gps) ? 'GPS baseline' : 'GPS course (single antenna)';
}

/** Legend name of the solution's estimate: smoothed, augmented or the paper's LKF. */
export function fusedLabel(d: SolutionData): string {
  if (isSmoothed(d)) return 'smoothed (RTS)';
  return d.model === 'augmented' ? 'fused (augmented)' : 'fused (LKF)';
}

const FORWARD_LABEL = 'forward filter';

export function trajectorySpec(d: SolutionData, theme: ThemeName, title = 'x/y trajectory'): PlotSpec {
  const s = d.series;
  const data: Data[] = [
    glTrace('INS', col(s, 'ins_east_m'), col(s, 'ins_north_m'), { color: ROLE_COLORS.ins, unit: 'm' }),
  ];
  if (d.gps) {
    const g = d.gps;
    if (hasFinite(col(g, 'ant1_east_m')))
      data.push(glTrace('GPS antenna 1', col(g, 'ant1_east_m'), col(g, 'ant1_north_m'),
        { color: ROLE_COLORS.ant1, mode: 'markers', size: 3, unit: 'm', visible: 'legendonly' }));
    if (hasFinite(col(g, 'ant2_east_m')))
      data.push(glTrace('GPS antenna 2', col(g, 'ant2_east_m'), col(g, 'ant2_north_m'),
        { color: ROLE_COLORS.ant2, mode: 'markers', size: 3, unit: 'm', visible: 'legendonly' }));
    data.push(glTrace('GPS centre', col(g, 'east_m'), col(g, 'north_m'),
      { color: ROLE_COLORS.gps, mode: 'markers', size: 4, unit: 'm' }));
  }
  if (hasFinite(col(s, 'ref_east_m')))
    data.push(glTrace('reference', col(s, 'ref_east_m'), col(s, 'ref_north_m'),
      { color: ROLE_COLORS.reference, dash: 'dot', unit: 'm', visible: 'legendonly' }));
  if (isSmoothed(d))
    data.push(glTrace(FORWARD_LABEL, col(s, 'forward_east_m'), col(s, 'forward_north_m'),
      { color: FORWARD_COLOR, dash: 'dash', unit: 'm' }));
  data.push(glTrace(fusedLabel(d), col(s, 'fused_east_m'), col(s, 'fused_north_m'),
    { color: ROLE_COLORS.fused, unit: 'm', width: 2 }));
  data.push(cursorTrace(ROLE_COLORS.pps));
  const layout = baseLayout(title, 'east (m)', 'north (m)', theme);
  layout.yaxis = { ...layout.yaxis, scaleanchor: 'x', scaleratio: 1 };
  layout.height = 520;
  return { data, layout, name: 'trajectory', timeAxis: false };
}

type Component = 'north' | 'east';

/** Fig. 12: one position component over time, INS vs GPS vs fused. */
export function componentSpec(d: SolutionData, c: Component, theme: ThemeName): PlotSpec {
  const s = d.series;
  const t = relTime(col(s, 't_gps_s'), d.t0_gps_s);
  const data: Data[] = [
    glTrace('INS', t, col(s, `ins_${c}_m`), { color: ROLE_COLORS.ins, unit: 'm' }),
  ];
  if (d.gps)
    data.push(glTrace('GPS', relTime(col(d.gps, 't_gps_s'), d.t0_gps_s), col(d.gps, `${c}_m`),
      { color: ROLE_COLORS.gps, mode: 'markers', size: 4, unit: 'm' }));
  if (isSmoothed(d))
    data.push(glTrace(FORWARD_LABEL, t, col(s, `forward_${c}_m`), { color: FORWARD_COLOR, dash: 'dash', unit: 'm' }));
  data.push(glTrace(fusedLabel(d), t, col(s, `fused_${c}_m`), { color: ROLE_COLORS.fused, unit: 'm' }));
  return { data, layout: baseLayout(`${c}(t)`, TIME_AXIS_TITLE, `${c} (m)`, theme), name: c, timeAxis: true };
}

/** Heading psi(t) from the INS, the GPS antenna baseline and the filter; breaks at wraps. */
export function headingSpec(d: SolutionData, theme: ThemeName): PlotSpec {
  const s = d.series;
  const t = relTime(col(s, 't_gps_s'), d.t0_gps_s);
  const ins = gapAtWraps(t, col(s, 'ins_heading_deg'));
  const fused = gapAtWraps(t, col(s, 'fused_heading_deg'));
  const data: Data[] = [glTrace('INS', ins.x, ins.y, { color: ROLE_COLORS.ins, unit: '°' })];
  if (d.gps) {
    const g = gapAtWraps(relTime(col(d.gps, 't_gps_s'), d.t0_gps_s), col(d.gps, 'heading_deg'));
    if (hasFinite(g.y)) data.push(glTrace(gpsHeadingLabel(d.gps), g.x, g.y, { color: ROLE_COLORS.gps, mode: 'markers', size: 4, unit: '°' }));
  }
  if (isSmoothed(d)) {
    const fw = gapAtWraps(t, col(s, 'forward_heading_deg'));
    data.push(glTrace(FORWARD_LABEL, fw.x, fw.y, { color: FORWARD_COLOR, dash: 'dash', unit: '°' }));
  }
  data.push(glTrace(fusedLabel(d), fused.x, fused.y, { color: ROLE_COLORS.fused, unit: '°' }));
  return { data, layout: baseLayout('heading ψ(t)', TIME_AXIS_TITLE, 'ψ (deg)', theme), name: 'heading', timeAxis: true };
}

export type SigmaKind = 'position' | 'velocity' | 'heading';

const SIGMA_COLS: Record<SigmaKind, { keys: [string, string][]; unit: string }> = {
  position: { keys: [['σ north', 'sd_north_m'], ['σ east', 'sd_east_m'], ['σ north (forward)', 'forward_sd_north_m'], ['σ east (forward)', 'forward_sd_east_m']], unit: 'm' },
  velocity: { keys: [['σ v north', 'sd_v_north_m_s'], ['σ v east', 'sd_v_east_m_s']], unit: 'm/s' },
  heading: { keys: [['σ ψ', 'sd_heading_deg']], unit: 'deg' },
};

/** Fig. 13: square roots of the covariance diagonal over time. */
export function sigmaSpec(d: SolutionData, kind: SigmaKind, theme: ThemeName): PlotSpec {
  const s = d.series;
  const t = relTime(col(s, 't_gps_s'), d.t0_gps_s);
  const { keys, unit } = SIGMA_COLS[kind];
  const colors = [ROLE_COLORS.fused, ROLE_COLORS.ins, ROLE_COLORS.fused, ROLE_COLORS.ins];
  const data = keys
    .map(([label, key], i) => ({ label, key, i }))
    .filter(({ key, i }) => i < 2 || hasFinite(col(s, key))) // forward sigmas only when smoothed
    .map(({ label, key, i }) => glTrace(label, t, col(s, key), { color: colors[i] ?? ROLE_COLORS.fused, unit, dash: i >= 2 ? 'dash' : 'solid' }));
  return {
    data,
    layout: baseLayout(`σ ${kind}`, TIME_AXIS_TITLE, `σ (${unit})`, theme),
    name: `sigma_${kind}`,
    timeAxis: true,
  };
}

export type InnovComponent = 'north_m' | 'east_m' | 'v_north_m_s' | 'v_east_m_s' | 'heading_deg';

export const INNOV_COMPONENTS: { key: InnovComponent; label: string; unit: string }[] = [
  { key: 'north_m', label: 'north', unit: 'm' },
  { key: 'east_m', label: 'east', unit: 'm' },
  { key: 'v_north_m_s', label: 'v north', unit: 'm/s' },
  { key: 'v_east_m_s', label: 'v east', unit: 'm/s' },
  { key: 'heading_deg', label: 'heading', unit: 'deg' },
];

/** Fraction of finite innovations inside +-k sigma. */
export function fractionInside(innov: number[], sd: number[], k = 3): number {
  let n = 0;
  let inside = 0;
  for (let i = 0; i < innov.length; i++) {
    const v = innov[i] as number;
    const s = sd[i] as number;
    if (!Number.isFinite(v) || !Number.isFinite(s)) continue;
    n++;
    if (Math.abs(v) <= k * s) inside++;
  }
  return n ? inside / n : Number.NaN;
}

/** Innovations of one measurement component with the filter's +-3 sigma (sqrt of S) band. */
export function innovationSpec(d: SolutionData, c: InnovComponent, theme: ThemeName): PlotSpec | null {
  const iv = d.innovations;
  const meta = INNOV_COMPONENTS.find((m) => m.key === c);
  if (!iv || !meta) return null;
  const y = col(iv, `innov_${c}`);
  if (!hasFinite(y)) return null;
  const sd = col(iv, `sd_innov_${c}`);
  const t = relTime(col(iv, 't_gps_s'), d.t0_gps_s);
  const data: Data[] = [];
  if (hasFinite(sd)) data.push(...bandTraces(t, sd, 3, ROLE_COLORS.band, '±3σ'));
  data.push(glTrace('innovation', t, y, { color: ROLE_COLORS.fused, mode: 'markers', size: 3, unit: meta.unit }));
  const frac = hasFinite(sd) ? fractionInside(y, sd) : Number.NaN;
  const title = `innovation ${meta.label}` + (Number.isFinite(frac) ? ` (${fmt(100 * frac, 1)} % inside ±3σ)` : '');
  return {
    data,
    layout: baseLayout(title, TIME_AXIS_TITLE, `${meta.label} (${meta.unit})`, theme),
    name: `innovation_${c}`,
    timeAxis: true,
  };
}

export interface ErrorSummary { rms: number; p95: number; max: number }

/** Horizontal error against the reference, with RMS / 95 % / max in the title. */
export function errorSpec(
  d: SolutionData,
  theme: ThemeName,
  summary?: Partial<ErrorSummary>,
): PlotSpec | null {
  const s = d.series;
  const eh = col(s, 'err_horizontal_m');
  if (!hasFinite(eh)) return null;
  const t = relTime(col(s, 't_gps_s'), d.t0_gps_s);
  const st = errorStats(eh);
  const rms = summary?.rms ?? st.rms;
  const p95 = summary?.p95 ?? st.p95;
  const max = summary?.max ?? st.max;
  const data: Data[] = [
    glTrace('horizontal', t, eh, { color: ROLE_COLORS.fused, unit: 'm', width: 2 }),
    glTrace('north', t, col(s, 'err_north_m'), { color: ROLE_COLORS.ant1, unit: 'm', visible: 'legendonly' }),
    glTrace('east', t, col(s, 'err_east_m'), { color: ROLE_COLORS.ant2, unit: 'm', visible: 'legendonly' }),
  ];
  // the metrics' figures score driving only; a zoomed window's figures are over what is shown
  const covers = summary?.rms !== undefined ? 'while driving (the metrics)' : 'in this window, every sample shown';
  const title = `horizontal error vs reference: RMS ${fmt(rms)} m, 95 % ${fmt(p95)} m, max ${fmt(max)} m<br><sub>${covers}; the plot shows every sample, standstill included</sub>`;
  const layout = baseLayout(title, TIME_AXIS_TITLE, 'error (m)', theme);
  return { data, layout, name: 'error', timeAxis: true };
}

/** Heading error against the reference (deg). */
export function headingErrorSpec(d: SolutionData, theme: ThemeName, driving?: { rms?: number }): PlotSpec | null {
  const s = d.series;
  const e = col(s, 'err_heading_deg');
  if (!hasFinite(e)) return null;
  const t = relTime(col(s, 't_gps_s'), d.t0_gps_s);
  const st = errorStats(e);
  // two different RMS figures: the metrics' (driving only) and the one of the samples shown
  const head = driving?.rms !== undefined
    ? `heading error vs reference: RMS ${fmt(driving.rms)}° while driving (the metrics)`
    : 'heading error vs reference';
  const layout = baseLayout(`${head}<br><sub>in the plot (every sample shown, standstill included): RMS ${fmt(st.rms)}°, max ${fmt(st.max)}°</sub>`, TIME_AXIS_TITLE, 'ψ error (deg)', theme);
  layout.yaxis = axis('ψ error (deg)', theme);
  return { data: [glTrace('heading error', t, e, { color: ROLE_COLORS.fused, unit: '°' })], layout, name: 'heading_error', timeAxis: true };
}

/** The fused position at time t (relative s) for the trajectory cursor; null outside. */
export function positionAt(d: SolutionData, tRel: number): { east_m: number; north_m: number } | null {
  const t = col(d.series, 't_gps_s');
  const n = t.length;
  if (n === 0) return null;
  const tq = tRel + d.t0_gps_s;
  if (tq < (t[0] as number) || tq > (t[n - 1] as number)) return null;
  let lo = 0;
  let hi = n - 1;
  while (hi - lo > 1) {
    const mid = (lo + hi) >> 1;
    if ((t[mid] as number) <= tq) lo = mid;
    else hi = mid;
  }
  const i = Math.abs((t[lo] as number) - tq) <= Math.abs((t[hi] as number) - tq) ? lo : hi;
  const e = col(d.series, 'fused_east_m')[i];
  const nn = col(d.series, 'fused_north_m')[i];
  if (e === undefined || nn === undefined || !Number.isFinite(e) || !Number.isFinite(nn)) return null;
  return { east_m: e, north_m: nn };
}
