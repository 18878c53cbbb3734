/** Parallel coordinates of a sweep: one axis per varied setting and per metric, one line per run. */
import type { Data } from 'plotly.js';
import type { SweepResultDoc } from '../api/types';
import { parcoordsDimensions, SWEEP_METRICS } from '../lib/sweep';
import { THEMES } from './theme';
import type { PlotSpec, ThemeName } from './types';

export function parcoordsSpec(result: SweepResultDoc, theme: ThemeName, metrics: readonly string[] = SWEEP_METRICS): PlotSpec | null {
  const { dims, rows } = parcoordsDimensions(result, metrics);
  if (!rows.length || !dims.length) return null;
  const colorDim = dims.find((d) => d.label === 'horizontal_rms_m') ?? dims[dims.length - 1];
  const c = THEMES[theme];
  const trace = {
    type: 'parcoords',
    name: 'runs',
    dimensions: dims.map((d) => ({ label: d.label, values: d.values, ...(d.tickvals ? { tickvals: d.tickvals, ticktext: d.ticktext } : {}) })),
    line: { color: colorDim?.values ?? [], colorscale: 'Viridis', reversescale: true, showscale: true, colorbar: { title: { text: colorDim?.label ?? '' } } },
    labelfont: { color: c.text }, tickfont: { color: c.text },
  } as unknown as Data;
  return {
    data: [trace],
    layout: {
      title: { text: `${rows.length} configurations: varied settings and metrics`, font: { size: 14 } },
      paper_bgcolor: c.paper, plot_bgcolor: c.plot,
      font: { color: c.text, family: 'system-ui, sans-serif', size: 12 },
      margin: { l: 80, r: 80, t: 110, b: 40 }, height: 480,
    },
    name: 'sweep_parcoords',
    timeAxis: false,
  };
}
