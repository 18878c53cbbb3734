/**
 * plotly.js, loaded on demand and only the parts a page draws: the core (the API and the SVG
 * `scatter` trace, all the solution page needs as a rule) first, then each further trace module
 * (`parcoords` for the sweep page, `scattergl` for a trace of GL_MIN_POINTS or more) the first
 * time a plot has a trace of that type (the core is 1.07 MB minified, the gl2d bundle used
 * before 1.6 MB; its evaluation took over a second on a slow machine). The solution page paints
 * its own content (header, metrics, warnings) first and asks for plotly after that paint.
 * `plotlyNow()` is the
 * core once loaded (null before); `plotlyFor(data)` the same once every trace type of `data` is
 * registered too.
 */
import type * as PlotlyNS from 'plotly.js';

export type PlotlyModule = typeof PlotlyNS;
type Core = PlotlyModule & { register(modules: unknown): void };

/** Trace modules outside the core, each its own chunk, fetched and registered when first drawn. */
const EXTRA_TRACES: Record<string, () => Promise<{ default: unknown }>> = {
  parcoords: () => import('plotly.js/lib/parcoords'),
  scattergl: () => import('plotly.js/lib/scattergl'),
};

let core: Core | null = null;
let pending: Promise<Core> | null = null;
const registered = new Set<string>(['scatter']);
const registering = new Map<string, Promise<void>>();

function loadCore(): Promise<Core> {
  pending ??= import('plotly.js/lib/core').then((m) => {
    core = m.default;
    return core;
  });
  return pending;
}

/** The trace types of `data` that the core does not draw and are not registered yet. */
export function missingTraces(data: ReadonlyArray<{ type?: string }>, known: ReadonlySet<string> = registered): string[] {
  const out = new Set<string>();
  for (const t of data) if (t.type && !known.has(t.type) && t.type in EXTRA_TRACES) out.add(t.type);
  return [...out];
}

/** The core with the trace modules of `types` registered (each fetched once). */
export async function loadPlotly(types: ReadonlyArray<string> = []): Promise<PlotlyModule> {
  const P = await loadCore();
  await Promise.all(types.filter((t) => !registered.has(t) && t in EXTRA_TRACES).map((t) => {
    let p = registering.get(t);
    if (!p) {
      p = (EXTRA_TRACES[t] as () => Promise<{ default: unknown }>)().then((m) => { P.register(m.default); registered.add(t); });
      registering.set(t, p);
    }
    return p;
  }));
  return P;
}

export function plotlyNow(): PlotlyModule | null {
  return core;
}

/** The module, at once, if it can draw every trace of `data` now; else null (use loadPlotly). */
export function plotlyFor(data: ReadonlyArray<{ type?: string }>): PlotlyModule | null {
  return core && missingTraces(data).length === 0 ? core : null;
}

/** Resolves after the next paint (a frame, then a task), or at once where there is no rAF. */
export function afterPaint(): Promise<void> {
  return new Promise((resolve) => {
    if (typeof requestAnimationFrame === 'undefined') { setTimeout(resolve, 0); return; }
    requestAnimationFrame(() => setTimeout(resolve, 0));
  });
}

/** Yield to the browser between chunks of work (scheduler.yield where available). */
export function yieldTask(): Promise<void> {
  const s = (globalThis as { scheduler?: { yield?: () => Promise<void> } }).scheduler;
  if (s?.yield) return s.yield();
  return new Promise((resolve) => setTimeout(resolve, 0));
}
