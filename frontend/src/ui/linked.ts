/**
 * Linked time axes, PlotJuggler's habits: zoom or pan one time plot (drag, or the mouse wheel)
 * and the others follow; after a short pause the owner re-fetches the window at full detail.
 * All linked plots start on the same range (the union of their data); one cursor line follows
 * the mouse across every time plot with the values under it; the zoom window is kept in the
 * URL (`t=a,b`), so a reload or a shared link opens the same window.
 */
import Plotly from 'plotly.js-gl2d-dist-min';
import { HELPER_PREFIX } from '../plots/types';
import { h } from './dom';
import type { PlotPanel } from './plot';

import { hashWithRange, rangeFromQuery, unionRange, valueAt, xRangeFromRelayout, type Range } from './timewindow';

export type { Range } from './timewindow';

export { hashWithRange, rangeFromQuery, unionRange, valueAt, xRangeFromRelayout } from './timewindow';

interface Cursor { line: HTMLElement; readout: HTMLElement }

type PlotData = { name?: string; x?: ArrayLike<number>; y?: ArrayLike<number> };
type Axis = { l2p?: (v: number) => number; _offset?: number; range?: number[] };

export class TimeLink {
  private panels: PlotPanel[] = [];
  private cursors = new Map<PlotPanel, Cursor>();
  private syncing = false;
  private timer: number | undefined;
  range: Range = null;
  /** The range every plot starts on and returns to on reset (union of the data). */
  home: Range = null;

  constructor(
    private readonly onWindow: (r: Range) => void,
    private readonly onHover?: (t: number | null) => void,
    private readonly debounceMs = 350,
    private readonly urlKey: string | null = 't',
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
    gd.on('plotly_hover', (ev) => {
      const x = ev.points[0]?.x;
      if (typeof x === 'number') { this.cursor(x, p); this.onHover?.(x); }
    });
    gd.on('plotly_unhover', () => { this.cursor(null); this.onHover?.(null); });
    const line = h('div', { class: 'time-cursor', 'aria-hidden': 'true' });
    const readout = h('div', { class: 'time-readout', 'aria-hidden': 'true' });
    line.hidden = true;
    readout.hidden = true;
    p.el.append(line, readout);
    this.cursors.set(p, { line, readout });
  }

  /**
   * After the plots are added: every plot on the same range, the URL's window if it names one
   * (then fetched at full detail), else the union of the plots' data.
   */
  async start(query?: URLSearchParams): Promise<void> {
    const xs = this.panels.flatMap((p) => ((p.gd as unknown as { data?: PlotData[] }).data ?? [])
      .filter((t) => !String(t.name ?? '').startsWith(HELPER_PREFIX)).map((t) => Array.from(t.x ?? [])));
    this.home = unionRange(xs);
    const fromUrl = query && this.urlKey ? rangeFromQuery(query, this.urlKey) : null;
    if (fromUrl) await this.setRange(fromUrl);
    else await this.apply(null);
  }

  private async apply(r: Range, source?: PlotPanel): Promise<void> {
    const target = r ?? this.home;
    this.syncing = true;
    try {
      const update = target ? { 'xaxis.range': [target[0], target[1]] as [number, number], 'xaxis.autorange': false } : { 'xaxis.autorange': true };
      await Promise.all(this.panels.filter((q) => q !== source).map((q) => Plotly.relayout(q.gd, update)));
    } finally {
      this.syncing = false;
    }
  }

  async setRange(r: Range, source?: PlotPanel): Promise<void> {
    this.range = r;
    // the source plot already shows r; the others get it now: the coarse view in the same frame
    await this.apply(r, r === null ? undefined : source);
    if (this.urlKey && typeof history !== 'undefined') {
      const next = hashWithRange(location.hash, r, this.urlKey);
      if (next !== location.hash) history.replaceState(history.state, '', next);
    }
    window.clearTimeout(this.timer);
    this.timer = window.setTimeout(() => this.onWindow(r), this.debounceMs);
  }

  /** One cursor line at time t on every time plot, with the values of its traces there. */
  cursor(t: number | null, source?: PlotPanel): void {
    for (const [p, c] of this.cursors) {
      const gd = p.gd as unknown as { _fullLayout?: { xaxis?: Axis; yaxis?: Axis }; data?: PlotData[] };
      const xa = gd._fullLayout?.xaxis;
      const ya = gd._fullLayout?.yaxis;
      if (t === null || !xa?.l2p || xa._offset === undefined || !ya?.l2p || ya._offset === undefined) {
        c.line.hidden = true; c.readout.hidden = true; continue;
      }
      const [x0, x1] = (xa.range ?? [Number.NaN, Number.NaN]) as [number, number];
      if (!(t >= Math.min(x0, x1) && t <= Math.max(x0, x1))) { c.line.hidden = true; c.readout.hidden = true; continue; }
      const px = xa._offset + xa.l2p(t) + p.gd.offsetLeft;
      const [yr0, yr1] = (ya.range ?? [0, 0]) as [number, number];
      const top = ya._offset + Math.min(ya.l2p(yr0), ya.l2p(yr1)) + p.gd.offsetTop;
      const height = Math.abs(ya.l2p(yr1) - ya.l2p(yr0));
      c.line.hidden = false;
      c.line.style.cssText = `left:${px}px;top:${top}px;height:${height}px`;
      c.line.dataset.t = String(t);
      if (p === source) { c.readout.hidden = true; continue; }
      const vals = (gd.data ?? []).filter((d) => !String(d.name ?? '').startsWith(HELPER_PREFIX) && d.x && d.y)
        .map((d) => ({ name: String(d.name ?? ''), v: valueAt(Array.from(d.x as ArrayLike<number>), Array.from(d.y as ArrayLike<number>), t) }))
        .filter((d) => Number.isFinite(d.v)).slice(0, 4);
      c.readout.hidden = vals.length === 0;
      c.readout.textContent = vals.map((d) => `${d.name} ${d.v.toPrecision(5)}`).join(' · ');
      c.readout.style.cssText = `left:${px + 6}px;top:${top}px`;
    }
  }

  /** Put the current range into a layout before re-rendering with new data. */
  applyRange<T extends { layout: { xaxis?: object } }>(spec: T): T {
    const r = this.range ?? this.home;
    if (r) spec.layout.xaxis = { ...(spec.layout.xaxis ?? {}), range: [...r], autorange: false };
    return spec;
  }

  clear(): void {
    this.panels = [];
    this.cursors.clear();
    window.clearTimeout(this.timer);
  }
}
