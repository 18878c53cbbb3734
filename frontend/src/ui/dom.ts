/** Tiny DOM helpers: h('div.cls', {attrs}, children). Text is always set as text, never as HTML. */
type Child = Node | string | number | null | undefined | false;
type Attrs = Record<string, string | number | boolean | null | undefined | EventListener>;

export function h<K extends keyof HTMLElementTagNameMap>(tag: K, attrs: Attrs = {}, ...children: (Child | Child[])[]): HTMLElementTagNameMap[K] {
  const el = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (v === null || v === undefined || v === false) continue;
    if (k.startsWith('on') && typeof v === 'function') el.addEventListener(k.slice(2).toLowerCase(), v);
    else if (k === 'class') el.className = String(v);
    else if (v === true) el.setAttribute(k, '');
    else el.setAttribute(k, String(v));
  }
  for (const c of children.flat()) {
    if (c === null || c === undefined || c === false) continue;
    el.append(c instanceof Node ? c : document.createTextNode(String(c)));
  }
  return el;
}

export function clear(el: Element): void {
  while (el.firstChild) el.removeChild(el.firstChild);
}

export function errorBox(message: string, details: { file: string | null; line: number | null; epoch: string | number | null; field: string | null; message: string }[] = []): HTMLElement {
  return h('div', { class: 'error-box', role: 'alert' },
    h('strong', {}, message),
    details.length
      ? h('ul', {}, details.map((d) => h('li', {}, [d.file, d.line != null ? `line ${d.line}` : null, d.epoch != null ? `epoch ${d.epoch}` : null, d.field ? `field ${d.field}` : null].filter(Boolean).join(', ') + (d.file || d.line != null || d.field ? ': ' : '') + d.message)))
      : null);
}

export function fmtDate(iso: string | null | undefined): string {
  if (!iso) return '–';
  const d = new Date(iso);
  return Number.isNaN(d.getTime()) ? iso : d.toISOString().replace('T', ' ').replace(/\.\d+Z$/, ' UTC');
}

export function fmtDuration(s: number | null | undefined): string {
  if (s === null || s === undefined || !Number.isFinite(s)) return '–';
  const whole = Math.round(s); // round first: 479.7 s is 8 min 00 s, not 7 min 60 s
  const m = Math.floor(whole / 60);
  const sec = whole - 60 * m;
  return `${m} min ${sec.toString().padStart(2, '0')} s`;
}

export function progressBar(fraction: number, label: string): HTMLElement {
  const pct = Math.round(Math.max(0, Math.min(1, fraction)) * 100);
  return h('div', { class: 'progress', role: 'progressbar', 'aria-valuemin': 0, 'aria-valuemax': 100, 'aria-valuenow': pct, 'aria-label': label },
    h('div', { class: 'progress-fill', style: `width:${pct}%` }), h('span', { class: 'progress-text' }, `${label} ${pct} %`));
}

/** Let the browser paint and handle input: one plot per task, no long task for a page of plots. */
export function nextTask(): Promise<void> {
  return new Promise((resolve) => setTimeout(resolve, 0));
}
