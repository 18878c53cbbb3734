import type { Data, Layout } from 'plotly.js';

/** Column-oriented series as the API delivers them; missing values are NaN (JSON null). */
export type Columns = Record<string, number[]>;

/** A plot: traces plus layout, ready for Plotly.react. Pure data, no DOM. */
export interface PlotSpec {
  data: Data[];
  layout: Partial<Layout>;
  /** Plot id used for the PNG / CSV file names. */
  name: string;
  /** true when the x axis is the shared time axis (relative seconds). */
  timeAxis: boolean;
}

export type ThemeName = 'light' | 'dark';

/** Traces whose name starts with this prefix are helpers (cursor, bands) not exported. */
export const HELPER_PREFIX = '_';
