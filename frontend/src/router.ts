/** Hash routes: every view is reproducible from its URL, e.g. #/compare?ids=3,5&baseline=3. */
export interface Route {
  name: 'list' | 'upload' | 'recording' | 'solution' | 'compare' | 'signin' | 'tokens' | 'invitations' | 'reset' | 'shared' | 'sweep' | 'notfound';
  id?: string;
  /** #/shared/<token>/solutions/<sub>: a solution below a shared recording */
  sub?: string;
  query: URLSearchParams;
}

export function parseHash(hash: string): Route {
  const h = hash.replace(/^#/, '') || '/';
  const [path = '/', qs = ''] = h.split('?', 2);
  const query = new URLSearchParams(qs);
  const parts = path.split('/').filter(Boolean);
  if (parts.length === 0 || (parts.length === 1 && parts[0] === 'recordings')) return { name: 'list', query };
  if (parts[0] === 'upload' && parts.length === 1) return { name: 'upload', query };
  if (parts[0] === 'compare' && parts.length === 1) return { name: 'compare', query };
  if (parts[0] === 'signin' && parts.length === 1) return { name: 'signin', query };
  if (parts[0] === 'auth' && parts[1] === 'tokens' && parts.length === 2) return { name: 'tokens', query };
  if (parts[0] === 'auth' && parts[1] === 'invitations' && parts.length === 2) return { name: 'invitations', query };
  if (parts[0] === 'reset' && parts.length === 1) return { name: 'reset', query };
  const ok = (s: string | undefined) => s !== undefined && /^[A-Za-z0-9_-]+$/.test(s);
  if (parts[0] === 'shared' && ok(parts[1])) {
    if (parts.length === 2) return { name: 'shared', id: parts[1], query };
    if (parts.length === 4 && parts[2] === 'solutions' && ok(parts[3])) return { name: 'shared', id: parts[1], sub: parts[3], query };
  }
  if (parts[0] === 'sweeps' && parts.length === 2 && ok(parts[1])) return { name: 'sweep', id: parts[1], query };
  if ((parts[0] === 'recordings' || parts[0] === 'solutions') && parts.length === 2) {
    const id = decodeURIComponent(parts[1] ?? '');
    if (/^[A-Za-z0-9_-]+$/.test(id))
      return { name: parts[0] === 'recordings' ? 'recording' : 'solution', id, query };
  }
  return { name: 'notfound', query };
}

export function idsParam(q: URLSearchParams, key = 'ids'): string[] {
  const ids = (q.get(key) ?? '')
    .split(',')
    .map((s) => s.trim())
    .filter((s) => /^[A-Za-z0-9_-]+$/.test(s));
  return [...new Set(ids)];
}

export function href(path: string, query?: Record<string, string | number | string[] | undefined | null>): string {
  const q = new URLSearchParams();
  for (const [k, v] of Object.entries(query ?? {})) {
    if (v === undefined || v === null || v === '') continue;
    q.set(k, Array.isArray(v) ? v.join(',') : String(v));
  }
  const s = q.toString().replace(/%2C/g, ',');
  return `#${path}${s ? '?' + s : ''}`;
}

/** Where to go after signing in: the `next` hash, never the sign-in page itself. */
export function nextAfterSignIn(query: URLSearchParams): string {
  const n = query.get('next') ?? '';
  return n.startsWith('#/') && !n.startsWith('#/signin') && !n.startsWith('#/reset') ? n : '#/';
}
