/** Recordings list: search, sort, filter by status and tag, delete with confirmation. */
import { api } from '../api/client';
import type { Recording } from '../api/types';
import { href } from '../router';
import { clear, fmtDate, fmtDuration, h } from '../ui/dom';
import { showError, statusBadge } from './common';

const SORTS: [string, string][] = [
  ['-created_at', 'newest first'], ['created_at', 'oldest first'], ['name', 'name A–Z'], ['-name', 'name Z–A'],
  ['-duration', 'longest first'], ['duration', 'shortest first'],
];
const STATUSES = ['', 'pending', 'processing', 'ready', 'failed'];

function place(r: Recording): string {
  const llh = (r.report?.recording as { base_llh?: number[] } | undefined)?.base_llh;
  return llh && llh.length >= 2 ? `${(llh[0] as number).toFixed(4)}° N, ${(llh[1] as number).toFixed(4)}° E` : '–';
}

export async function listView(root: HTMLElement, query: URLSearchParams, signal: AbortSignal): Promise<void> {
  const q = query.get('q') ?? '';
  const sort = query.get('sort') ?? '-created_at';
  const status = query.get('status') ?? '';
  const tag = query.get('tag') ?? '';
  const go = (patch: Record<string, string>) => {
    const next = { q, sort, status, tag, ...patch };
    location.hash = href('/', next);
  };
  const search = h('input', { type: 'search', id: 'rec-search', value: q, placeholder: 'name contains…' });
  search.addEventListener('keydown', (e) => { if (e.key === 'Enter') go({ q: search.value }); });
  search.addEventListener('change', () => go({ q: search.value }));
  const sortSel = h('select', { id: 'rec-sort' }, SORTS.map(([v, l]) => h('option', { value: v, selected: v === sort }, l)));
  sortSel.addEventListener('change', () => go({ sort: sortSel.value }));
  const statusSel = h('select', { id: 'rec-status' }, STATUSES.map((s) => h('option', { value: s, selected: s === status }, s || 'any')));
  statusSel.addEventListener('change', () => go({ status: statusSel.value }));
  const tagIn = h('input', { type: 'text', id: 'rec-tag', value: tag, placeholder: 'tag' });
  tagIn.addEventListener('change', () => go({ tag: tagIn.value.trim() }));

  const tableHost = h('div', { id: 'rec-table' }, 'Loading…');
  root.append(
    h('h1', {}, 'Recordings'),
    h('div', { class: 'toolbar', role: 'search' },
      h('label', { for: 'rec-search' }, 'Search'), search,
      h('label', { for: 'rec-sort' }, 'Sort'), sortSel,
      h('label', { for: 'rec-status' }, 'Status'), statusSel,
      h('label', { for: 'rec-tag' }, 'Tag'), tagIn,
      h('a', { class: 'button', href: '#/upload' }, 'Upload a recording')),
    tableHost,
  );
  const dialog = confirmDialog();
  root.append(dialog.el);

  const load = async () => {
    try {
      const page = await api.recordings({ q, sort, status: status || undefined, tag: tag || undefined, limit: 200 });
      if (signal.aborted) return;
      clear(tableHost);
      if (page.items.length === 0) {
        tableHost.append(h('p', {}, q || status || tag ? 'No recording matches.' : 'No recordings yet. ', h('a', { href: '#/upload' }, 'Upload one.')));
        return;
      }
      tableHost.append(h('p', { class: 'muted' }, `${page.total} recording${page.total === 1 ? '' : 's'}`));
      tableHost.append(h('table', { class: 'data' },
        h('thead', {}, h('tr', {}, ['Name', 'Created', 'Place (base)', 'Duration', 'Status', 'Tags', 'Solutions', ''].map((c) => h('th', { scope: 'col' }, c)))),
        h('tbody', {}, page.items.map((r) => h('tr', { 'data-id': r.id },
          h('td', {}, h('a', { href: `#/recordings/${r.id}` }, r.name)),
          h('td', {}, fmtDate(r.created_at)),
          h('td', {}, place(r)),
          h('td', {}, fmtDuration(r.duration_s)),
          h('td', {}, statusBadge(r.status)),
          h('td', {}, r.tags.map((t) => h('a', { class: 'tag', href: href('/', { tag: t }) }, t))),
          h('td', {}, String(r.n_solutions)),
          h('td', {}, h('button', {
            type: 'button', class: 'danger small', 'aria-label': `Delete ${r.name}`,
            onclick: async () => {
              if (!(await dialog.ask(`Delete recording “${r.name}” with its ${r.n_solutions} solution(s)? This cannot be undone.`))) return;
              try { await api.deleteRecording(r.id); await load(); } catch (e) { showError(tableHost, e); }
            },
          }, 'Delete')))))));
    } catch (e) {
      clear(tableHost);
      showError(tableHost, e);
    }
  };
  await load();
}

/** A modal confirmation (native <dialog>: focus trapped, Esc cancels). */
export function confirmDialog(): { el: HTMLDialogElement; ask: (msg: string) => Promise<boolean> } {
  const msg = h('p', { id: 'confirm-msg' });
  const ok = h('button', { type: 'button', class: 'danger', id: 'confirm-ok' }, 'Delete');
  const cancel = h('button', { type: 'button', id: 'confirm-cancel' }, 'Cancel');
  const el = h('dialog', { 'aria-labelledby': 'confirm-msg' }, msg, h('div', { class: 'row' }, cancel, ok));
  return {
    el,
    ask: (text) => new Promise<boolean>((resolve) => {
      msg.textContent = text;
      const done = (v: boolean) => { el.close(); ok.onclick = null; cancel.onclick = null; resolve(v); };
      ok.onclick = () => done(true);
      cancel.onclick = () => done(false);
      el.oncancel = () => done(false);
      el.showModal();
      cancel.focus();
    }),
  };
}
