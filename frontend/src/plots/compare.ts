/**
 * Compare plots: several solutions overlaid, one stable colour each; optionally relative to a
 * baseline solution (its values interpolated onto each solution's time stamps and subtracted).
 */
import type { Data } from 'plotly.js';
import { baseLayout, ROLE_COLORS, TIME_AXIS_TITLE } from './theme';
import { col, glTrace } from './traces';
import type { Columns, PlotSpec, ThemeName } from './types';
import { gapAtWraps, hasFinite, interpMany, relTime, unwrapDeg, wrapDiffDeg } from './util';

export interface CompareEntry {
  id: string;
  label: string;
  color: string;
  series: Columns;
  gps?: Columns | null;
}

export function compareTrajectorySpec(entries: CompareEntry[], theme: ThemeName): PlotSpec {
  const data: Data[] = [];
  const first = entries[0];
  if (first?.gps)
    data.push(glTrace('GPS centre', col(first.gps, 'east_m'), col(first.gps, 'north_m'),
      { color: ROLE_COLORS.reference, mode: 'markers', size: 3, unit: 'm' }));
  for (const e of entries)
    data.push(glTrace(e.label, col(e.series, 'fused_east_m'), col(e.series, 'fused_north_m'), { color: e.color, unit: 'm' }));
  const layout = baseLayout('x/y trajectories (each solution\'s estimate: smoothed when RTS is on, else forward)', 'east (m)', 'north (m)', theme);
  layout.yaxis = { ...layout.yaxis, scaleanchor: 'x', scaleratio: 1 };
  layout.height = 520;
  return { data, layout, name: 'compare_trajectory', timeAxis: false };
}

/**
 * One column of every solution over time; with a baseline, each minus the baseline's value
 * interpolated at its times (the baseline itself is then identically 0 and left out).
 */
export function compareColumnSpec(
  entries: CompareEntry[],
  key: string,
  opts: {
    title: string; unit: string; name: string; t0_gps_s: number; baselineId?: string | null;
    /** an angle in degrees: differences wrapped to (-180, 180], the absolute plot broken at wraps */
    angular?: boolean;
    /** what the figure covers, shown under its title (e.g. "every IMU sample, smoothed estimate") */
    covers?: string;
    /** x axis title (default: t − t₀) */
    timeTitle?: string;
  },
  theme: ThemeName,
): PlotSpec | null {
  const base = opts.baselineId != null ? entries.find((e) => e.id === opts.baselineId) : undefined;
  const data: Data[] = [];
  for (const e of entries) {
    let y = col(e.series, key);
    if (!hasFinite(y)) continue;
    const tAbs = col(e.series, 't_gps_s');
    let x = relTime(tAbs, opts.t0_gps_s);
    if (base) {
      if (e.id === base.id) continue;
      // an angle's baseline is interpolated unwrapped (359 -> 1 passes 0, not 180)
      const yBase = opts.angular ? unwrapDeg(col(base.series, key)) : col(base.series, key);
      const yb = interpMany(col(base.series, 't_gps_s'), yBase, tAbs);
      y = y.map((v, i) => (opts.angular ? wrapDiffDeg(v - (yb[i] as number)) : v - (yb[i] as number)));
    }
    if (opts.angular) ({ x, y } = gapAtWraps(x, y));
    data.push(glTrace(e.label, x, y, { color: e.color, unit: opts.unit }));
  }
  if (data.length === 0) return null;
  const head = base ? `${opts.title} − baseline (${base.label})` : opts.title;
  const title = opts.covers ? `${head}<br><sub>${opts.covers}</sub>` : head;
  const yTitle = base ? `Δ ${opts.title} (${opts.unit})` : `${opts.title} (${opts.unit})`;
  return { data, layout: baseLayout(title, opts.timeTitle ?? TIME_AXIS_TITLE, yTitle, theme), name: opts.name, timeAxis: true };
}

/** Horizontal distance of each fused trajectory from the baseline's fused trajectory. */
export function distanceToBaselineSpec(
  entries: CompareEntry[],
  baselineId: string,
  t0_gps_s: number,
  theme: ThemeName,
): PlotSpec | null {
  const base = entries.find((e) => e.id === baselineId);
  if (!base) return null;
  const tb = col(base.series, 't_gps_s');
  const data: Data[] = [];
  for (const e of entries) {
    if (e.id === base.id) continue;
    const t = col(e.series, 't_gps_s');
    const bn = interpMany(tb, col(base.series, 'fused_north_m'), t);
    const be = interpMany(tb, col(base.series, 'fused_east_m'), t);
    const n = col(e.series, 'fused_north_m');
    const ea = col(e.series, 'fused_east_m');
    const dist = t.map((_, i) => Math.hypot((n[i] as number) - (bn[i] as number), (ea[i] as number) - (be[i] as number)));
    data.push(glTrace(e.label, relTime(t, t0_gps_s), dist, { color: e.color, unit: 'm' }));
  }
  if (data.length === 0) return null;
  return {
    data,
    layout: baseLayout(`horizontal distance to baseline (${base.label})<br><sub>every IMU sample, each solution's estimate</sub>`, TIME_AXIS_TITLE, 'distance (m)', theme),
    name: 'distance_to_baseline',
    timeAxis: true,
  };
}
