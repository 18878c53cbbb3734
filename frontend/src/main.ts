import './style.css';
import { api, authState, onUnauthorized } from './api/client';
import { parseHash } from './router';
import { clear, h } from './ui/dom';
import { initTheme } from './ui/theme';
import { invitationsView, renderUserBox, resetView, signInView, tokensView } from './views/auth';
import { listView } from './views/list';
import { uploadView } from './views/upload';

// the views with plots load plotly.js: fetched on first use, so the list page stays light
const plotViews = () => import('./views/plotviews');

const main = document.getElementById('main') as HTMLElement;
let controller: AbortController | null = null;

async function route(): Promise<void> {
  controller?.abort();
  const ctl = new AbortController();
  controller = ctl;
  clear(main);
  const view = h('div', { class: 'view' });
  main.append(view);
  const r = parseHash(location.hash);
  if (r.name !== 'shared') authState.shareToken = null;
  document.querySelectorAll('header nav a').forEach((a) => {
    const target = a.getAttribute('href') ?? '';
    a.toggleAttribute('aria-current', (r.name === 'list' && target === '#/') || (r.name === 'upload' && target === '#/upload'));
  });
  try {
    switch (r.name) {
      case 'list': await listView(view, r.query, ctl.signal); break;
      case 'upload': uploadView(view); break;
      case 'recording': await (await plotViews()).recordingView(view, r.id as string, ctl.signal); break;
      case 'solution': await (await plotViews()).solutionView(view, r.id as string, ctl.signal); break;
      case 'compare': await (await plotViews()).compareView(view, r.query, ctl.signal); break;
      case 'signin': signInView(view, r.query, () => void refreshUser()); break;
      case 'tokens': await tokensView(view); break;
      case 'invitations': await invitationsView(view, () => void refreshUser()); break;
      case 'reset': resetView(view, r.query); break;
      case 'shared': await (await plotViews()).sharedView(view, r.id as string, r.sub, ctl.signal); break;
      case 'sweep': await (await plotViews()).sweepView(view, r.id as string, ctl.signal); break;
      default: view.append(h('h1', {}, 'Not found'), h('p', {}, h('a', { href: '#/' }, 'Back to the recordings')));
    }
  } finally {
    if (!ctl.signal.aborted) {
      view.dataset.ready = '1';
      performance.mark('view-ready'); // the benchmark's "interactive" (scripts/bench_dashboard.py)
    }
  }
}

let accounts = false;

async function refreshUser(): Promise<void> {
  const box = document.getElementById('user-box');
  if (box && accounts) await renderUserBox(box);
}

// a 401 means: no session or it expired -> the sign-in page, back to where we were afterwards
onUnauthorized(() => {
  const cur = location.hash || '#/';
  const name = parseHash(cur).name;
  if (name === 'signin' || name === 'reset') return; // pages for people who are not signed in
  const box = document.getElementById('user-box');
  if (box) box.textContent = '';
  location.hash = `#/signin?next=${encodeURIComponent(cur)}`;
});

async function banner(): Promise<void> {
  const el = document.getElementById('banner');
  if (!el) return;
  try {
    const info = await api.info();
    if (info.mode === 'accounts') {
      accounts = true;
      const name = parseHash(location.hash).name;
      if (name !== 'shared' && name !== 'reset') await refreshUser();
    } else if (/single.?user|local/i.test(info.mode)) {
      el.className = 'banner';
      el.textContent = `Local single-user mode: no sign-in, everyone with access to this address sees all recordings. (${info.name} ${info.code_version ?? info.version})`;
    }
  } catch {
    el.className = 'banner error';
    el.textContent = 'The server is not reachable.';
  }
}

initTheme();
window.addEventListener('hashchange', () => void route());
void banner();
void route();
