/**
 * Linked time axes: zoom/pan one time plot and the others follow; after a short pause the owner
 * re-fetches the window at full detail. Hovering a time reports it (for the trajectory cursor).
 */
import Plotly from 'plotly.js-gl2d-dist-min';
import type { PlotPanel } from './plot';

export type Range = [number, number] | null;

/** Extract the new x range from a plotly_relayout event; null = autorange; undefined = no x change. */
export function xRangeFromRelayout(ev: Record<string, unknown>): Range | undefined {
  const a = ev['xaxis.range[0]'];
  const b = ev['xaxis.range[1]'];
  if (typeof a === 'number' && typeof b === 'number') return [a, b];
  const r = ev['xaxis.range'];
  if (Array.isArray(r) && typeof r[0] === 'number' && typeof r[1] === 'number') return [r[0], r[1]];
  if (ev['xaxis.autorange'] === true) return null;
  return undefined;
}

export class TimeLink {
  private panels: PlotPanel[] = [];
  private syncing = false;
  private timer: number | undefined;
  range: Range = null;

  constructor(
    private readonly onWindow: (r: Range) => void,
    private readonly onHover?: (t: number | null) => void,
    private readonly debounceMs = 350,
  ) {}

  add(p: PlotPanel): void {
    this.panels.push(p);
    const gd = p.plotly;
    gd.on('plotly_relayout', (ev) => {
      if (this.syncing) return;
      const r = xRangeFromRelayout(ev as unknown as Record<string, unknown>);
      if (r === undefined) return;
      void this.setRange(r, p);
    });
    if (this.onHover) {
      gd.on('plotly_hover', (ev) => {
        const x = ev.points[0]?.x;
        if (typeof x === 'number') this.onHover?.(x);
      });
      gd.on('plotly_unhover', () => this.onHover?.(null));
    }
  }

  async setRange(r: Range, source?: PlotPanel): Promise<void> {
    this.range = r;
    this.syncing = true;
    try {
      const update = r ? { 'xaxis.range': r, 'xaxis.autorange': false } : { 'xaxis.autorange': true };
      await Promise.all(this.panels.filter((q) => q !== source).map((q) => Plotly.relayout(q.gd, update)));
    } finally {
      this.syncing = false;
    }
    window.clearTimeout(this.timer);
    this.timer = window.setTimeout(() => this.onWindow(r), this.debounceMs);
  }

  /** Put the current range into a layout before re-rendering with new data. */
  applyRange<T extends { layout: { xaxis?: object } }>(spec: T): T {
    if (this.range) spec.layout.xaxis = { ...(spec.layout.xaxis ?? {}), range: [...this.range], autorange: false };
    return spec;
  }

  clear(): void {
    this.panels = [];
    window.clearTimeout(this.timer);
  }
}
