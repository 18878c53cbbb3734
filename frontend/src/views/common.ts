import { ApiError } from '../api/client';
import type { ApiErrorBody } from '../api/types';
import type { Warning } from '../lib/checks';
import { errorBox, h } from '../ui/dom';

/** A view renders into `root` and returns a cleanup function. */
export type View = (root: HTMLElement, signal: AbortSignal) => Promise<void> | void;

export function errorOf(e: unknown): ApiErrorBody {
  if (e instanceof ApiError) return e.body;
  return { code: 'client_error', message: e instanceof Error ? e.message : String(e), details: [] };
}

export function showError(target: HTMLElement, e: unknown): void {
  const b = errorOf(e);
  target.append(errorBox(b.message, b.details));
}

export function statusBadge(status: string): HTMLElement {
  return h('span', { class: `badge status-${status}` }, status);
}

export function section(title: string, ...children: (Node | null)[]): HTMLElement {
  const id = 'sec-' + title.toLowerCase().replace(/[^a-z0-9]+/g, '-');
  return h('section', { class: 'card', 'aria-labelledby': id }, h('h2', { id }, title), ...children);
}

export function kvTable(rows: [string, string][], caption?: string): HTMLTableElement {
  return h('table', { class: 'kv' }, caption ? h('caption', {}, caption) : null,
    h('tbody', {}, rows.map(([k, v]) => h('tr', {}, h('th', { scope: 'row' }, k), h('td', {}, v)))));
}

export function sleep(ms: number, signal?: AbortSignal): Promise<void> {
  return new Promise((resolve) => {
    const t = setTimeout(resolve, ms);
    signal?.addEventListener('abort', () => { clearTimeout(t); resolve(); }, { once: true });
  });
}

/** The warnings at the top of a page: red where the result is worse than the GNSS alone. */
export function checksBox(warnings: Warning[]): HTMLElement | null {
  if (!warnings.length) return null;
  return h('div', { id: 'self-checks', class: 'checks', role: 'status' },
    h('strong', {}, warnings.some((w) => w.level === 'bad') ? 'This result is not to be trusted as it is' : 'Warnings from the self-checks'),
    h('ul', {}, warnings.map((w) => h('li', { class: w.level === 'bad' ? 'bad' : 'warn', 'data-code': w.code }, w.message))));
}
