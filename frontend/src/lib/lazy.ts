/**
 * Draw only what is on screen: elements are watched with an IntersectionObserver (with a margin,
 * so a plot is drawn a little before it scrolls in) and their work runs one job at a time, with
 * a yield to the browser between jobs, so no two plots are drawn in one task.
 */
import { yieldTask } from './plotly';

export const LAZY_MARGIN_PX = 600;

export class LazyRunner {
  private io: IntersectionObserver | null = null;
  private readonly handlers = new Map<Element, () => void>();
  private chain: Promise<void> = Promise.resolve();
  private closed = false;

  constructor(private readonly marginPx = LAZY_MARGIN_PX) {
    if (typeof IntersectionObserver !== 'undefined')
      this.io = new IntersectionObserver((entries) => {
        for (const e of entries) if (e.isIntersecting) this.handlers.get(e.target)?.();
      }, { rootMargin: `${marginPx}px 0px ${marginPx}px 0px` });
  }

  /** `onNear` is called each time el comes within the margin of the viewport. */
  watch(el: Element, onNear: () => void): void {
    this.handlers.set(el, onNear);
    if (this.io) this.io.observe(el);
    else onNear(); // no observer (old browser, tests): everything is near
  }

  /** Is el within the margin of the viewport now (synchronous). */
  near(el: Element, marginPx = this.marginPx): boolean {
    if (typeof window === 'undefined' || !this.io) return true;
    const b = el.getBoundingClientRect();
    return b.bottom > -marginPx && b.top < window.innerHeight + marginPx;
  }

  /** Is el on screen now (no margin). */
  onScreen(el: Element): boolean {
    return this.near(el, 0);
  }

  /** Runs job after the jobs before it, with a yield to the browser in between. */
  run(job: () => Promise<void>): Promise<void> {
    const p = this.chain.then(async () => {
      if (this.closed) return;
      await yieldTask();
      if (this.closed) return;
      try { await job(); } catch { /* keep what is drawn */ }
    });
    this.chain = p;
    return p;
  }

  close(): void {
    this.closed = true;
    this.io?.disconnect();
    this.handlers.clear();
  }
}
