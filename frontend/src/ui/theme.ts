import type { ThemeName } from '../plots/types';

const KEY = 'fieldrun.theme';
const listeners = new Set<(t: ThemeName) => void>();

export function currentTheme(): ThemeName {
  return document.documentElement.dataset.theme === 'dark' ? 'dark' : 'light';
}

export function setTheme(t: ThemeName): void {
  document.documentElement.dataset.theme = t;
  try { localStorage.setItem(KEY, t); } catch { /* private mode */ }
  const b = document.getElementById('theme-toggle');
  if (b) {
    b.setAttribute('aria-pressed', String(t === 'dark'));
    b.textContent = t === 'dark' ? 'Light theme' : 'Dark theme';
  }
  listeners.forEach((f) => f(t));
}

export function initTheme(): void {
  let t: ThemeName = 'light';
  try {
    const s = localStorage.getItem(KEY);
    if (s === 'dark' || s === 'light') t = s;
    else if (window.matchMedia?.('(prefers-color-scheme: dark)').matches) t = 'dark';
  } catch { /* ignore */ }
  setTheme(t);
  document.getElementById('theme-toggle')?.addEventListener('click', () => setTheme(currentTheme() === 'dark' ? 'light' : 'dark'));
}

export function onThemeChange(f: (t: ThemeName) => void): () => void {
  listeners.add(f);
  return () => listeners.delete(f);
}
