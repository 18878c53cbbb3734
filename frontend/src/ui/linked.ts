/**
 * Linked time axes, PlotJuggler's habits: zoom or pan one time plot (drag, or the mouse wheel)
 * and the others follow; the owner re-fetches the window at full detail (at once after a drag,
 * after a short pause while the wheel turns).
 * All linked plots start on the same range (the union of their data); one cursor line follows
 * the mouse across every time plot with the values under it; the zoom window is kept in the
 * URL (`t=a,b`), so a reload or a shared link opens the same window.
 *
 * Speed: a zoom redraws the plots on screen at once from the data they hold (the coarse view)
 * and asks for the window's detail after a short pause (wheel gestures send several relayouts);
 * the off-screen plots wait for their detail, drawn once on the new range, and get the coarse
 * redraw (one per task, no long task) only when their detail has not come after `laterMs`. A view that knows its plots' data before drawing them
 * can `preset` the range, so the first draw is already on it (no relayout of every plot).
 */
import { loadPlotly, plotlyNow } from '../lib/plotly';
import { HELPER_PREFIX, type PlotSpec } from '../plots/types';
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
  private later: PlotPanel[] = [];
  private gen = 0;
  private presetDone = false;
  /** When the mouse wheel last turned over a linked plot (a wheel gesture sends several relayouts). */
  private lastWheelMs = -Infinity;
  range: Range = null;
  /** The range every plot starts on and returns to on reset (union of the data). */
  home: Range = null;

  constructor(
    private readonly onWindow: (r: Range) => void,
    private readonly onHover?: (t: number | null) => void,
    private readonly debounceMs = 120,
    private readonly urlKey: string | null = 't',
    private readonly laterMs = 1500,
  ) {}

  add(p: PlotPanel): void {
    this.panels.push(p);
    const gd = p.plotly;
    p.gd.addEventListener('wheel', () => { this.lastWheelMs = performance.now(); }, { capture: true, passive: true });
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
   * Before the first draw: the home range from the specs' data and the URL's window (if any),
   * so that `applyRange` draws every plot on it at once. Returns the range to draw.
   */
  preset(specs: ReadonlyArray<PlotSpec>, query?: URLSearchParams): Range {
    this.home = unionRange(specs.flatMap((s) => s.data as PlotData[])
      .filter((t) => !String(t.name ?? '').startsWith(HELPER_PREFIX)).map((t) => Array.from(t.x ?? [])));
    this.range = query && this.urlKey ? rangeFromQuery(query, this.urlKey) : null;
    this.presetDone = true;
    return this.range ?? this.home;
  }

  /**
   * After the plots are added: every plot on the same range, the URL's window if it names one
   * (then fetched at full detail), else the union of the plots' data.
   */
  async start(query?: URLSearchParams): Promise<void> {
    if (this.presetDone) { // drawn on the range already: only the URL's window needs its detail
      if (this.range) this.onWindow(this.range);
      return;
    }
    const xs = this.panels.flatMap((p) => ((p.gd as unknown as { data?: PlotData[] }).data ?? [])
      .filter((t) => !String(t.name ?? '').startsWith(HELPER_PREFIX)).map((t) => Array.from(t.x ?? [])));
    this.home = unionRange(xs);
    const fromUrl = query && this.urlKey ? rangeFromQuery(query, this.urlKey) : null;
    if (fromUrl) await this.setRange(fromUrl);
    else await this.apply(null);
  }

  private async apply(r: Range, source?: PlotPanel): Promise<void> {
    const target = r ?? this.home;
    const gen = ++this.gen;
    const update = target ? { 'xaxis.range': [target[0], target[1]] as [number, number], 'xaxis.autorange': false } : { 'xaxis.autorange': true };
    const others = this.panels.filter((q) => q !== source);
    const h = typeof window === 'undefined' ? 0 : window.innerHeight;
    const onScreen = (q: PlotPanel) => { const b = q.gd.getBoundingClientRect(); return b.bottom > 0 && b.top < h; };
    this.later = others.filter((q) => !onScreen(q));
    await this.relayout(others.filter(onScreen), update);
    // the others one per task, unless the next zoom or their detail has come first
    if (this.later.length) await new Promise((res) => setTimeout(res, this.laterMs));
    while (this.later.length && gen === this.gen) {
      await new Promise((res) => setTimeout(res, 0));
      const q = this.later.shift();
      if (q && gen === this.gen) await this.relayout([q], update);
    }
  }

  private async relayout(ps: PlotPanel[], update: Record<string, unknown>): Promise<void> {
    if (!ps.length) return;
    const Plotly = plotlyNow() ?? (await loadPlotly());
    this.syncing = true;
    try {
      await Promise.all(ps.map((q) => {
        const t0 = performance.now(); // a User Timing entry per coarse redraw (performance traces)
        return Plotly.relayout(q.gd, update).then(() => { performance.measure(`relayout:${q.spec.name}`, { start: t0 }); });
      }));
    } finally {
      this.syncing = false;
    }
  }

  /** A plot about to be drawn with the current range (its detail): no coarse redraw for it. */
  settled(p: PlotPanel): void {
    this.later = this.later.filter((q) => q !== p);
  }

  async setRange(r: Range, source?: PlotPanel): Promise<void> {
    this.range = r;
    // the detail is asked for while the coarse view is drawn: at once after a drag (one
    // relayout), after a short pause during a wheel gesture (one relayout per wheel step)
    window.clearTimeout(this.timer);
    const wheeling = performance.now() - this.lastWheelMs < 2 * this.debounceMs;
    if (wheeling) this.timer = window.setTimeout(() => this.onWindow(r), this.debounceMs);
    else this.onWindow(r); // the requests go out before the coarse redraws, which overlap them
    if (this.urlKey && typeof history !== 'undefined') {
      const next = hashWithRange(location.hash, r, this.urlKey);
      if (next !== location.hash) history.replaceState(history.state, '', next);
    }
    // the source plot already shows r; the others on screen get it now (the coarse view)
    await this.apply(r, r === null ? undefined : source);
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
    this.later = [];
    this.gen++;
    this.cursors.clear();
    window.clearTimeout(this.timer);
  }
}
