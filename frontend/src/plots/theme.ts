import type { Layout, LayoutAxis } from 'plotly.js';
import type { ThemeName } from './types';

export interface ThemeColors {
  paper: string;
  plot: string;
  text: string;
  grid: string;
  zero: string;
}

export const THEMES: Record<ThemeName, ThemeColors> = {
  light: { paper: '#ffffff', plot: '#ffffff', text: '#1d2430', grid: '#e3e7ee', zero: '#a9b2c1' },
  dark: { paper: '#161b22', plot: '#161b22', text: '#d8dee9', grid: '#2d3440', zero: '#5c6677' },
};

/** Colours by role, identical in every plot (INS, GPS antennas, fused, reference). */
export const ROLE_COLORS = {
  ins: '#d62728',
  gps: '#2ca02c',
  ant1: '#9467bd',
  ant2: '#8c564b',
  fused: '#1f77b4',
  reference: '#7f7f7f',
  pps: '#ff7f0e',
  marker: '#e377c2',
  band: 'rgba(127,127,127,0.25)',
} as const;

export function axis(title: string, theme: ThemeName, extra: Partial<LayoutAxis> = {}): Partial<LayoutAxis> {
  const c = THEMES[theme];
  return {
    title: { text: title },
    gridcolor: c.grid,
    zerolinecolor: c.zero,
    linecolor: c.zero,
    automargin: true,
    ...extra,
  };
}

/** Base layout: every axis gets a title with its unit. */
export function baseLayout(
  title: string,
  xTitle: string,
  yTitle: string,
  theme: ThemeName,
): Partial<Layout> {
  const c = THEMES[theme];
  return {
    title: { text: title, font: { size: 14 } },
    paper_bgcolor: c.paper,
    plot_bgcolor: c.plot,
    font: { color: c.text, family: 'system-ui, sans-serif', size: 12 },
    xaxis: axis(xTitle, theme),
    yaxis: axis(yTitle, theme),
    margin: { l: 60, r: 20, t: title.includes('<br>') ? 62 : 40, b: 50 },
    legend: { orientation: 'h', y: -0.25 },
    hovermode: 'closest',
    uirevision: 'keep',
    height: 320,
  };
}

export const TIME_AXIS_TITLE = 't − t₀ (s)';
