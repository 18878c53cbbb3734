/** Live job progress: server-sent events when available, polling otherwise. */
import { API, api, FINISHED } from '../api/client';
import type { Job } from '../api/types';
import { clear, errorBox, progressBar } from '../ui/dom';

export function watchJob(jobId: string, host: HTMLElement, signal: AbortSignal, onDone: (j: Job) => void): void {
  const show = (j: Job) => {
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
