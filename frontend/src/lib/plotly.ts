/**
 * plotly.js, loaded on demand: evaluating it takes over a second on a slow machine, so the
 * solution page paints its own content (header, metrics, warnings) first and asks for plotly
 * after that paint. `plotlyNow()` is the module once loaded (null before).
 */
import type * as PlotlyNS from 'plotly.js';

export type PlotlyModule = typeof PlotlyNS;

let mod: PlotlyModule | null = null;
let pending: Promise<PlotlyModule> | null = null;

export function loadPlotly(): Promise<PlotlyModule> {
  pending ??= import('plotly.js-gl2d-dist-min').then((m) => {
    mod = m.default as unknown as PlotlyModule;
    return mod;
  });
  return pending;
}

export function plotlyNow(): PlotlyModule | null {
  return mod;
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
