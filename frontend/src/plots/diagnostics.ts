/**
 * Diagnostic plots of one solution: NIS per update against its chi-square 95 % interval, the
 * autocorrelation of the normalised innovations with the 95 % whiteness bound, the estimated
 * sensor biases of the augmented model, and forward minus smoothed position. Pure.
 */
import type { Data } from 'plotly.js';
import { chi2Bounds95, fractionOutside, type WhitenessDiag } from '../lib/diagnostics';
import type { SolutionData } from './solution';
import { baseLayout, ROLE_COLORS, TIME_AXIS_TITLE } from './theme';
import { col, glTrace } from './traces';
import { HELPER_PREFIX, type PlotSpec, type ThemeName } from './types';
import { fmt, hasFinite, relTime } from './util';

/** NIS of every update with the chi-square(dof) 2.5 % / 97.5 % quantiles of its dof. */
export function nisSpec(d: SolutionData, theme: ThemeName): PlotSpec | null {
  const iv = d.innovations;
  if (!iv) return null;
  const nis = col(iv, 'nis');
  if (!hasFinite(nis)) return null;
  const t = relTime(col(iv, 't_gps_s'), d.t0_gps_s);
  const dofCol = col(iv, 'dof');
  // without a dof column: the number of finite innovation components of the row
  const dof = dofCol.length === nis.length ? dofCol : nis.map((_, i) =>
    ['north_m', 'east_m', 'v_north_m_s', 'v_east_m_s', 'heading_deg'].filter((c) => Number.isFinite(col(iv, `innov_${c}`)[i] as number)).length);
  const bounds = dof.map((k) => chi2Bounds95(k));
  const frac = fractionOutside(nis, dof);
  const data: Data[] = [
    glTrace('χ² 97.5 %', t, bounds.map((b) => b[1]), { color: ROLE_COLORS.reference, dash: 'dash', unit: '' }),
    glTrace('χ² 2.5 %', t, bounds.map((b) => b[0]), { color: ROLE_COLORS.reference, dash: 'dot', unit: '' }),
    glTrace('NIS', t, nis, { color: ROLE_COLORS.fused, mode: 'markers', size: 4, unit: '' }),
  ];
  const title = `NIS vs χ²(dof) 95 %` + (Number.isFinite(frac) ? `: ${fmt(100 * frac, 1)} % outside (5 % expected)` : '');
  const layout = baseLayout(title, TIME_AXIS_TITLE, 'NIS (dimensionless)', theme);
  layout.yaxis = { ...layout.yaxis, type: 'log' };
  return { data, layout, name: 'nis', timeAxis: true };
}

/**
 * Autocorrelation r_k of the normalised innovations at lags 1..K, drawn as stems (the bundle has
 * no bar trace), with the +-1.96/sqrt(N) bound of a white sequence.
 */
export function whitenessSpec(w: { north: WhitenessDiag | null; east: WhitenessDiag | null }, theme: ThemeName): PlotSpec | null {
  type Comp = [string, WhitenessDiag, string, number];
  const comps: Comp[] = [];
  if (w.north) comps.push(['north', w.north, ROLE_COLORS.fused, -0.1]);
  if (w.east) comps.push(['east', w.east, ROLE_COLORS.ins, 0.1]);
  if (comps.length === 0) return null;
  const data: Data[] = [];
  let maxLag = 1;
  let bound = 0;
  for (const [label, diag, color, dx] of comps) {
    const lags = diag.autocorrelation.map((_, i) => i + 1);
    maxLag = Math.max(maxLag, lags.length);
    bound = Math.max(bound, diag.bound_95);
    const sx: number[] = [];
    const sy: number[] = [];
    diag.autocorrelation.forEach((r, i) => { sx.push(i + 1 + dx, i + 1 + dx, Number.NaN); sy.push(0, r, Number.NaN); });
    data.push({ type: 'scatter', name: `${HELPER_PREFIX}${label} stems`, x: sx, y: sy, mode: 'lines', line: { color, width: 6 }, showlegend: false, hoverinfo: 'skip' });
    const tag = diag.white === null ? '' : diag.white ? ' (white)' : ' (not white)';
    data.push({
      type: 'scatter', name: `${label}${tag}`, x: lags.map((k) => k + dx), y: diag.autocorrelation, mode: 'markers',
      marker: { color, size: 7 }, hovertemplate: `${label} lag %{x:.0f}: r = %{y:.3f}<extra></extra>`,
    });
  }
  const xs = [0.5, maxLag + 0.5];
  data.push(
    { type: 'scatter', name: '±95 % bound', x: xs, y: [bound, bound], mode: 'lines', line: { color: ROLE_COLORS.reference, dash: 'dash', width: 1 }, hoverinfo: 'skip' },
    { type: 'scatter', name: `${HELPER_PREFIX}bound lower`, x: xs, y: [-bound, -bound], mode: 'lines', line: { color: ROLE_COLORS.reference, dash: 'dash', width: 1 }, showlegend: false, hoverinfo: 'skip' },
  );
  const layout = baseLayout(`whiteness of the innovations: autocorrelation, bound ±${fmt(bound)}`, 'lag (updates)', 'autocorrelation r_k (dimensionless)', theme);
  layout.xaxis = { ...layout.xaxis, dtick: 1, range: xs };
  return { data, layout, name: 'whiteness', timeAxis: false };
}

/** Bias estimates of the augmented model over time: accelerometers (m/s²) or gyro z (deg/s). */
export function biasSpec(d: SolutionData, kind: 'acc' | 'gyro', theme: ThemeName): PlotSpec | null {
  const s = d.series;
  const t = relTime(col(s, 't_gps_s'), d.t0_gps_s);
  const keys: [string, string, string][] = kind === 'acc'
    ? [['b ax', 'est_b_ax_m_s2', ROLE_COLORS.fused], ['b ay', 'est_b_ay_m_s2', ROLE_COLORS.ins]]
    : [['b gz', 'est_b_gz_deg_s', ROLE_COLORS.fused]];
  const unit = kind === 'acc' ? 'm/s²' : 'deg/s';
  const present = keys.filter(([, k]) => hasFinite(col(s, k)));
  if (present.length === 0) return null;
  const data = present.map(([label, k, color]) => glTrace(label, t, col(s, k), { color, unit }));
  const title = kind === 'acc' ? 'estimated accelerometer biases' : 'estimated gyro z bias';
  return { data, layout: baseLayout(title, TIME_AXIS_TITLE, `bias (${unit})`, theme), name: `bias_${kind}`, timeAxis: true };
}

/** Horizontal distance between the forward filter and the smoothed (RTS) solution. */
export function forwardMinusSmoothedSpec(d: SolutionData, theme: ThemeName): PlotSpec | null {
  const s = d.series;
  const y = col(s, 'forward_minus_smoothed_m');
  if (!hasFinite(y)) return null;
  const t = relTime(col(s, 't_gps_s'), d.t0_gps_s);
  return {
    data: [glTrace('|forward − smoothed|', t, y, { color: ROLE_COLORS.fused, unit: 'm' })],
    layout: baseLayout('forward filter minus smoothed (horizontal)', TIME_AXIS_TITLE, 'distance (m)', theme),
    name: 'forward_minus_smoothed',
    timeAxis: true,
  };
}
