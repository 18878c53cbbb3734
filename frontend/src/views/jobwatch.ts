/** Live job progress: server-sent events when available, polling otherwise. */
import { API, api, FINISHED } from '../api/client';
import type { Job } from '../api/types';
import { clear, errorBox, progressBar } from '../ui/dom';

/** A recording's status while its processing job is in a given state (one source for badge and bar). */
export function recordingStatusOfJob(jobStatus: string): string {
  return ({ queued: 'pending', running: 'processing', succeeded: 'ready' } as Record<string, string>)[jobStatus] ?? jobStatus;
}

/**
 * Show a job's progress in `host`; with `badge`, the page's status badge follows the same job
 * state (mapped by `statusOf`), so badge and bar never disagree.
 */
export function watchJob(jobId: string, host: HTMLElement, signal: AbortSignal, onDone: (j: Job) => void,
  badge?: { el: HTMLElement; statusOf: (jobStatus: string) => string }): void {
  const show = (j: Job) => {
    if (badge) {
      const st = badge.statusOf(j.status);
      badge.el.textContent = st;
      badge.el.className = `badge status-${st}`;
    }
    clear(host);
    host.append(progressBar(j.progress ?? 0, `${j.kind} ${j.status}${j.phase ? ' · ' + j.phase : ''}`));
    if (j.error) host.append(errorBox(j.error.message, j.error.details));
  };
  let finished = false;
  const finish = (j: Job) => {
    if (finished) return;
    finished = true;
    show(j);
    onDone(j);
  };
  const poll = async () => {
    while (!signal.aborted && !finished) {
      try {
        const j = await api.job(jobId);
        if (FINISHED.has(j.status)) { finish(j); return; }
        show(j);
      } catch { /* transient; keep polling */ }
      await new Promise((r) => setTimeout(r, 700));
    }
  };
  if (typeof EventSource === 'undefined') { void poll(); return; }
  const es = new EventSource(`${API}/jobs/${jobId}/events`);
  signal.addEventListener('abort', () => es.close(), { once: true });
  const handle = (ev: MessageEvent<string>) => {
    try {
      const j = JSON.parse(ev.data) as Job;
      if (FINISHED.has(j.status)) { es.close(); finish(j); } else show(j);
    } catch { /* ignore malformed */ }
  };
  es.addEventListener('job', handle as EventListener);
  es.addEventListener('end', handle as EventListener);
  es.onerror = () => { es.close(); if (!finished) void poll(); };
}
