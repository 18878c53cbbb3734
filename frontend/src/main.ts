import './style.css';
import { api } from './api/client';
import { parseHash } from './router';
import { clear, h } from './ui/dom';
import { initTheme } from './ui/theme';
import { compareView } from './views/compare';
import { listView } from './views/list';
import { recordingView } from './views/recording';
import { solutionView } from './views/solution';
import { uploadView } from './views/upload';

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
  document.querySelectorAll('header nav a').forEach((a) => {
    const target = a.getAttribute('href') ?? '';
    a.toggleAttribute('aria-current', (r.name === 'list' && target === '#/') || (r.name === 'upload' && target === '#/upload'));
  });
  try {
    switch (r.name) {
      case 'list': await listView(view, r.query, ctl.signal); break;
      case 'upload': uploadView(view); break;
      case 'recording': await recordingView(view, r.id as string, ctl.signal); break;
      case 'solution': await solutionView(view, r.id as string, ctl.signal); break;
      case 'compare': await compareView(view, r.query, ctl.signal); break;
      default: view.append(h('h1', {}, 'Not found'), h('p', {}, h('a', { href: '#/' }, 'Back to the recordings')));
    }
  } finally {
    if (!ctl.signal.aborted) view.dataset.ready = '1';
  }
}

async function banner(): Promise<void> {
  const el = document.getElementById('banner');
  if (!el) return;
  try {
    const info = await api.info();
    if (/single.?user|local/i.test(info.mode)) {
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
