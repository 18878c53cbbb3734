/**
 * Plot builders for a recording's processing report and series: the time-reference channel with
 * the PPS and marker pulses (paper Fig. 3), clock-fit residuals, temperature, raw IMU channels,
 * GPS quality (fix state per epoch) and the baseline length error of Fig. 9.
 */
import type { Data, Shape } from 'plotly.js';
import { baseLayout, ROLE_COLORS, TIME_AXIS_TITLE } from './theme';
import { col, glTrace } from './traces';
import type { Columns, PlotSpec, ThemeName } from './types';
import { hasFinite, relTime } from './util';

/** Integer GPS seconds of the detected PPS edges inside [t0, t1] (both in t_gps_s). */
export function ppsInWindow(first_pps_t_gps_s: number, last_pps_t_gps_s: number, t0: number, t1: number, maxMarks = 400): number[] {
  const a = Math.max(Math.ceil(first_pps_t_gps_s), Math.ceil(t0));
  const b = Math.min(Math.floor(last_pps_t_gps_s), Math.floor(t1));
  if (!(b >= a) || b - a + 1 > maxMarks) return [];
  const out: number[] = [];
  for (let s = a; s <= b; s++) out.push(s);
  return out;
}

function vline(x: number, color: string, dash: 'dot' | 'solid'): Partial<Shape> {
  return { type: 'line', xref: 'x', yref: 'paper', x0: x, x1: x, y0: 0, y1: 1, line: { color, width: 1, dash } };
}

export interface SyncInfo {
  first_pps_t_gps_s?: number;
  last_pps_t_gps_s?: number;
  marker_t_gps_s?: number;
}

/**
 * The time-reference channel (V) with the PPS edges the clock fit placed at integer GPS seconds
 * (dotted) and the manual marker (solid). PPS marks are drawn only when the window holds at most
 * 400 of them, so zoom in to see them.
 */
export function timeReferenceSpec(c: Columns, sync: SyncInfo, t0_gps_s: number, theme: ThemeName): PlotSpec {
  const tAbs = col(c, 't_gps_s');
  const key = Object.keys(c).find((k) => k !== 't_gps_s') ?? 'time_reference_V';
  const t = relTime(tAbs, t0_gps_s);
  const data: Data[] = [glTrace('time reference', t, col(c, key), { color: ROLE_COLORS.fused, unit: 'V', width: 1 })];
  const shapes: Partial<Shape>[] = [];
  let nPps = 0;
  if (tAbs.length && sync.first_pps_t_gps_s !== undefined && sync.last_pps_t_gps_s !== undefined) {
    const pps = ppsInWindow(sync.first_pps_t_gps_s, sync.last_pps_t_gps_s, tAbs[0] as number, tAbs[tAbs.length - 1] as number);
    nPps = pps.length;
    for (const p of pps) shapes.push(vline(p - t0_gps_s, ROLE_COLORS.pps, 'dot'));
    if (pps.length)
      data.push(glTrace('PPS (fit)', pps.map((p) => p - t0_gps_s), pps.map(() => 5.3), { color: ROLE_COLORS.pps, mode: 'markers', size: 6, unit: 'V' }));
  }
  if (sync.marker_t_gps_s !== undefined) {
    const m = sync.marker_t_gps_s - t0_gps_s;
    shapes.push(vline(m, ROLE_COLORS.marker, 'solid'));
    data.push(glTrace('marker', [m], [5.6], { color: ROLE_COLORS.marker, mode: 'markers', size: 9, unit: 'V' }));
  }
  const layout = baseLayout(nPps ? `time reference: ${nPps} PPS edges in view` : 'time reference (zoom in for the PPS edges)', TIME_AXIS_TITLE, 'u (V)', theme);
  layout.shapes = shapes;
  return { data, layout, name: 'time_reference', timeAxis: true };
}

/** Clock-fit residuals of the PPS edges (ms) when the report carries them per pulse. */
export function clockResidualSpec(pps_t_gps_s: number[], residuals_s: number[], t0_gps_s: number, theme: ThemeName): PlotSpec {
  return {
    data: [glTrace('residual', relTime(pps_t_gps_s, t0_gps_s), residuals_s.map((r) => r * 1000), { color: ROLE_COLORS.fused, mode: 'markers', size: 4, unit: 'ms' })],
    layout: baseLayout('DAQ clock fit: PPS edge residuals', TIME_AXIS_TITLE, 'residual (ms)', theme),
    name: 'clock_residuals',
    timeAxis: true,
  };
}

/** Channels over time; null when none of them has data (the plot is then not shown). */
export function channelsSpec(c: Columns, keys: string[], title: string, yTitle: string, unit: string, name: string, t0_gps_s: number, theme: ThemeName): PlotSpec | null {
  const t = relTime(col(c, 't_gps_s'), t0_gps_s);
  const palette = [ROLE_COLORS.fused, ROLE_COLORS.ins, ROLE_COLORS.gps, ROLE_COLORS.ant1, ROLE_COLORS.ant2, ROLE_COLORS.pps, ROLE_COLORS.marker];
  const data = keys.filter((k) => hasFinite(col(c, k))).map((k, i) => glTrace(k, t, col(c, k), { color: palette[i % palette.length] ?? ROLE_COLORS.fused, unit, width: 1 }));
  if (data.length === 0) return null;
  return { data, layout: baseLayout(title, TIME_AXIS_TITLE, yTitle, theme), name, timeAxis: true };
}

export const Q_LABELS: Record<number, { label: string; color: string }> = {
  1: { label: 'fixed (Q=1)', color: '#2ca02c' },
  2: { label: 'float (Q=2)', color: '#ff7f0e' },
  4: { label: 'DGPS (Q=4)', color: '#1f77b4' },
  5: { label: 'single (Q=5)', color: '#d62728' },
};

/** Count of epochs per solution quality Q (NaN = no solution). */
export function countQ(q: number[]): Map<number, number> {
  const m = new Map<number, number>();
  for (const v of q) if (Number.isFinite(v)) m.set(v, (m.get(v) ?? 0) + 1);
  return m;
}

/** GPS epochs by fix quality over time: one marker trace per Q value. */
export function gpsQualitySpec(c: Columns, kind: string, t0_gps_s: number, theme: ThemeName): PlotSpec | null {
  const t = relTime(col(c, 't_gps_s'), t0_gps_s);
  const q = col(c, 'q');
  const data: Data[] = [];
  for (const [qv, n] of [...countQ(q).entries()].sort((a, b) => a[0] - b[0])) {
    const meta = Q_LABELS[qv] ?? { label: `Q=${qv}`, color: ROLE_COLORS.reference };
    const x: number[] = [];
    const y: number[] = [];
    q.forEach((v, i) => { if (v === qv) { x.push(t[i] as number); y.push(v); } });
    data.push(glTrace(`${meta.label}: ${n} epochs`, x, y, { color: meta.color, mode: 'markers', size: 4 }));
  }
  if (data.length === 0) return null;
  const layout = baseLayout(`${kind.replace('_', ' ')}: solution quality per epoch`, TIME_AXIS_TITLE, 'Q (1 fixed, 2 float, 4 DGPS)', theme);
  layout.height = 240;
  return { data, layout, name: `gps_quality_${kind}`, timeAxis: true };
}

/** Fig. 9: GPS antenna baseline length minus the nominal length, in mm. */
export function baselineErrorSpec(c: Columns, kind: string, t0_gps_s: number, theme: ThemeName): PlotSpec | null {
  const e = col(c, 'baseline_error_m');
  if (!hasFinite(e)) return null;
  const t = relTime(col(c, 't_gps_s'), t0_gps_s);
  return {
    data: [glTrace('baseline length error', t, e.map((v) => v * 1000), { color: ROLE_COLORS.gps, mode: 'lines+markers', size: 3, unit: 'mm', width: 1 })],
    layout: baseLayout(`${kind.replace('_', ' ')}: antenna baseline length error (Fig. 9)`, TIME_AXIS_TITLE, 'error (mm)', theme),
    name: `baseline_error_${kind}`,
    timeAxis: true,
  };
}
