/** A plot on the page: Plotly div plus "PNG" and "CSV" buttons. */
import { loadPlotly, missingTraces, plotlyFor } from '../lib/plotly';
import type { PlotlyHTMLElement } from 'plotly.js';
import { specToCsv } from '../plots/csv';
import { thinLines } from '../plots/thin';
import type { PlotSpec } from '../plots/types';
import { h } from './dom';

export function downloadText(filename: string, text: string, mime = 'text/csv'): void {
  const url = URL.createObjectURL(new Blob([text], { type: mime }));
  const a = h('a', { href: url, download: filename });
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 1000);
}

const CONFIG = { responsive: true, displaylogo: false, scrollZoom: false } as const;
/** Time plots zoom with the mouse wheel (PlotJuggler's habit). */
const TIME_CONFIG = { ...CONFIG, scrollZoom: true } as const;

export class PlotPanel {
  readonly el: HTMLElement;
  readonly gd: HTMLDivElement;
  spec: PlotSpec;

  constructor(spec: PlotSpec) {
    this.spec = spec;
    this.gd = h('div', { class: 'plot', 'data-plot': spec.name, role: 'img', 'aria-label': titleOf(spec) });
    const png = h('button', { type: 'button', class: 'small', onclick: () => void this.png() }, 'PNG');
    png.setAttribute('aria-label', `Download ${spec.name} as PNG`);
    const csv = h('button', { type: 'button', class: 'small', onclick: () => this.csv() }, 'CSV');
    csv.setAttribute('aria-label', `Download ${spec.name} data as CSV`);
    this.el = h('figure', { class: 'plot-panel' }, h('div', { class: 'plot-tools' }, png, csv), this.gd);
  }

  get plotly(): PlotlyHTMLElement {
    return this.gd as unknown as PlotlyHTMLElement;
  }

  async render(spec: PlotSpec = this.spec): Promise<void> {
    this.spec = spec;
    this.gd.setAttribute('aria-label', titleOf(spec));
    const t0 = performance.now();
    // at once once loaded (no extra task between appending the plot and drawing it); a trace
    // type outside plotly's core (parcoords, scattergl) is fetched the first time it is drawn
    // time plots: each line thinned to its own extremes per pixel column (the CSV keeps all)
    const drawn = spec.timeAxis ? thinLines(spec.data, this.gd.clientWidth || window.innerWidth) : spec.data;
    const data = drawn as ReadonlyArray<{ type?: string }>;
    const Plotly = plotlyFor(data) ?? (await loadPlotly(missingTraces(data)));
    await Plotly.react(this.gd, drawn, spec.layout, spec.timeAxis ? TIME_CONFIG : CONFIG);
    performance.measure(`plot:${spec.name}`, { start: t0 }); // scripts/bench_dashboard.py
  }

  async png(): Promise<void> {
    const Plotly = await loadPlotly();
    await Plotly.downloadImage(this.plotly, { format: 'png', filename: this.spec.name, width: 1200, height: (this.spec.layout.height as number | undefined) ?? 500 });
  }

  csv(): void {
    downloadText(`${this.spec.name}.csv`, specToCsv(this.spec));
  }

  destroy(): void {
    void loadPlotly().then((Plotly) => Plotly.purge(this.gd));
  }
}

function titleOf(spec: PlotSpec): string {
  const t = spec.layout.title;
  const text = typeof t === 'string' ? t : (t?.text ?? spec.name);
  return text.replace(/<br\s*\/?>/g, ' — ').replace(/<[^>]+>/g, '');
}
