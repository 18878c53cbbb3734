import type { Data } from 'plotly.js';
import { HELPER_PREFIX } from './types';

export interface TraceOpts {
  color: string;
  mode?: 'lines' | 'markers' | 'lines+markers';
  width?: number;
  size?: number;
  dash?: 'solid' | 'dot' | 'dash';
  visible?: boolean | 'legendonly';
  /** Unit shown on hover, e.g. "m". */
  unit?: string;
}

/**
 * Traces with at least this many points are drawn with WebGL (scattergl); smaller ones as SVG.
 * A browser keeps at most ~16 WebGL contexts per page and every scattergl plot takes some, so a
 * dashboard of a dozen WebGL plots loses the oldest ones (blank plots). The server decimates
 * every series to max_points, so SVG is the common case and WebGL serves the big traces.
 */
export const GL_MIN_POINTS = 5000;

export function traceType(n: number): 'scatter' | 'scattergl' {
  return n >= GL_MIN_POINTS ? 'scattergl' : 'scatter';
}

/**
 * An SVG marker is one DOM node per point: a marker trace with more points than this is drawn as
 * a thin line instead (a 60-minute recording's GPS fixes, innovations and NIS at pixel width are
 * 1000-3000 points each, 40-450 ms per plot as markers). Short traces keep their markers.
 */
export const MARKER_MAX_POINTS = 1000;

export function modeFor(mode: NonNullable<TraceOpts['mode']>, n: number): NonNullable<TraceOpts['mode']> {
  return mode !== 'lines' && n > MARKER_MAX_POINTS ? 'lines' : mode;
}

/** A scatter trace: WebGL for big traces, SVG otherwise (see GL_MIN_POINTS, MARKER_MAX_POINTS). */
export function glTrace(name: string, x: number[], y: number[], o: TraceOpts): Data {
  const asked = o.mode ?? 'lines';
  const mode = modeFor(asked, x.length);
  const t: Data = {
    type: traceType(x.length),
    name,
    x,
    y,
    mode,
    hovertemplate: `${name}: %{y:.3f}${o.unit ? ' ' + o.unit : ''}<extra></extra>`,
  };
  if (mode !== 'markers') t.line = { color: o.color, width: o.width ?? (asked === 'lines' ? 1.5 : 1), dash: o.dash ?? 'solid' };
  if (mode !== 'lines') t.marker = { color: o.color, size: o.size ?? 4 };
  if (o.visible !== undefined) t.visible = o.visible;
  return t;
}

/** +-k sigma band drawn as two traces (lower, then upper filled to it). */
export function bandTraces(x: number[], sd: number[], k: number, color: string, label: string): Data[] {
  const upper = sd.map((s) => k * s);
  const lower = sd.map((s) => -k * s);
  return [
    {
      type: traceType(x.length),
      name: `${HELPER_PREFIX}${label} lower`,
      x,
      y: lower,
      mode: 'lines',
      line: { color, width: 0.5 },
      showlegend: false,
      hoverinfo: 'skip',
    },
    {
      type: traceType(x.length),
      name: label,
      x,
      y: upper,
      mode: 'lines',
      line: { color, width: 0.5 },
      fill: 'tonexty',
      fillcolor: color,
      hoverinfo: 'skip',
    },
  ];
}

/** The hover cursor on the trajectory (a single big marker), not exported. */
export function cursorTrace(color: string): Data {
  return {
    type: 'scatter',
    name: `${HELPER_PREFIX}cursor`,
    x: [],
    y: [],
    mode: 'markers',
    marker: { color, size: 12, symbol: 'circle-open', line: { width: 3, color } },
    showlegend: false,
    hoverinfo: 'skip',
  };
}

export function col(c: Record<string, number[]> | null | undefined, key: string): number[] {
  return (c && c[key]) || [];
}
