/**
 * Typed client of the REST API under /api/v1 (same origin). Response types come from ./types,
 * which derives them from the generated OpenAPI schemas (./schema.d.ts, `npm run gen:api`);
 * request bodies are checked against the generated request schemas with `satisfies`.
 */
import type { Columns } from '../plots/types';
import { decodeSeries, decodeSeriesBatch, SERIES_BATCH_MEDIA_TYPE, SERIES_MEDIA_TYPE } from './series_binary';
import type {
  ApiErrorBody, ApiToken, ApiTokenCreated, AutotuneRequest, Comparison, ConfigDefaults, FormatInfo, Info, Job,
  JsonObject, LoginResult, Me, Page, PasswordChanged, Recording, Schemas, SeriesColumns, SeriesQuery, SeriesResponse, SeriesWindowRequest,
  ShareKind, ShareLinkCreated, ShareList, SharedObject, Solution, Sweep, SweepDoc, Team, TeamInvitation, TeamShare, MyInvitation,
} from './types';

export const API = 'api/v1';

export class ApiError extends Error {
  constructor(
    public readonly status: number,
    public readonly body: ApiErrorBody,
  ) {
    super(body.message);
    this.name = 'ApiError';
  }
}

/** Parse the error envelope {"error": {...}}; anything else becomes a generic http_error. */
export function parseErrorBody(status: number, text: string): ApiErrorBody {
  try {
    const j = JSON.parse(text) as { error?: Partial<ApiErrorBody>; detail?: unknown };
    if (j && j.error && typeof j.error.message === 'string')
      return { code: j.error.code ?? 'http_error', message: j.error.message, details: j.error.details ?? [] };
  } catch {
    /* not JSON */
  }
  return { code: 'http_error', message: `HTTP ${status}${text ? ': ' + text.slice(0, 200) : ''}`, details: [] };
}

function url(path: string, query?: Record<string, string | number | undefined | null>): string {
  const q = new URLSearchParams();
  for (const [k, v] of Object.entries(query ?? {})) if (v !== undefined && v !== null && v !== '') q.set(k, String(v));
  const s = q.toString();
  return `${API}${path}${s ? '?' + s : ''}`;
}

/** Credentials of this page: the CSRF token of the session (accounts mode) and a share-link token. */
export const authState: { csrf: string | null; shareToken: string | null } = { csrf: null, shareToken: null };

/** Called on a 401 (accounts mode: no or expired session); main.ts shows the sign-in page. */
let unauthorizedHandler: ((path: string) => void) | null = null;
export function onUnauthorized(fn: (path: string) => void): void { unauthorizedHandler = fn; }

/** The value of cookie `name` in a document.cookie string, or null. */
export function cookieValue(cookie: string, name: string): string | null {
  for (const part of cookie.split(';')) {
    const i = part.indexOf('=');
    if (i < 0) continue;
    if (part.slice(0, i).trim() === name) {
      const v = part.slice(i + 1).trim();
      try { return decodeURIComponent(v); } catch { return v; }
    }
  }
  return null;
}

const UNSAFE = new Set(['POST', 'PUT', 'PATCH', 'DELETE']);

/**
 * Headers that carry the page's credentials: X-Share-Token on every request of a shared link,
 * X-CSRF-Token on unsafe methods (from the login answer, else from the fr_csrf cookie).
 */
export function authHeaders(method: string, state: { csrf: string | null; shareToken: string | null }, cookie = ''): Record<string, string> {
  const out: Record<string, string> = {};
  if (state.shareToken) out['X-Share-Token'] = state.shareToken;
  if (UNSAFE.has(method.toUpperCase())) {
    const csrf = state.csrf ?? cookieValue(cookie, 'fr_csrf');
    if (csrf) out['X-CSRF-Token'] = csrf;
  }
  return out;
}

function docCookie(): string {
  return typeof document === 'undefined' ? '' : document.cookie;
}

/** Headers for XMLHttpRequest / fetch calls made outside `request` (uploads). */
export function credentialHeaders(method: string): Record<string, string> {
  return authHeaders(method, authState, docCookie());
}

export function handleUnauthorized(status: number, path: string): void {
  if (status === 401 && !path.startsWith('/auth/login') && !authState.shareToken) unauthorizedHandler?.(path);
}

async function request<T>(method: string, path: string, body?: unknown, query?: Record<string, string | number | undefined | null>): Promise<T> {
  const init: RequestInit = { method, headers: { Accept: 'application/json', ...credentialHeaders(method) }, credentials: 'same-origin' };
  if (body !== undefined) {
    init.body = JSON.stringify(body);
    init.headers = { ...init.headers, 'Content-Type': 'application/json' };
  }
  const r = await fetch(url(path, query), init);
  const text = await r.text();
  if (!r.ok) {
    handleUnauthorized(r.status, path);
    throw new ApiError(r.status, parseErrorBody(r.status, text));
  }
  return (text ? JSON.parse(text) : undefined) as T;
}

/**
 * A series window: asks for the binary body (float32 columns, a tenth of the JSON's parse work)
 * and takes JSON when that is what comes back.
 */
async function requestSeries(path: string, query: Record<string, string | number | undefined>): Promise<Columns> {
  const init: RequestInit = { method: 'GET', headers: { Accept: `${SERIES_MEDIA_TYPE}, application/json;q=0.5`, ...credentialHeaders('GET') }, credentials: 'same-origin' };
  const r = await fetch(url(path, query), init);
  if (!r.ok) {
    handleUnauthorized(r.status, path);
    throw new ApiError(r.status, parseErrorBody(r.status, await r.text()));
  }
  if ((r.headers.get('content-type') ?? '').startsWith(SERIES_MEDIA_TYPE)) return decodeSeries(await r.arrayBuffer());
  return seriesToColumns((await r.json()) as SeriesResponse);
}

/** Several windows of one solution in one POST (binary batch body, JSON if that comes back). */
async function requestSeriesBatch(path: string, items: SeriesWindowRequest[]): Promise<Columns[]> {
  const init: RequestInit = {
    method: 'POST', credentials: 'same-origin', body: JSON.stringify({ items } satisfies Schemas['SeriesBatchRequest']),
    headers: { Accept: `${SERIES_BATCH_MEDIA_TYPE}, application/json;q=0.5`, 'Content-Type': 'application/json', ...credentialHeaders('POST') },
  };
  const r = await fetch(url(path), init);
  if (!r.ok) {
    handleUnauthorized(r.status, path);
    throw new ApiError(r.status, parseErrorBody(r.status, await r.text()));
  }
  if ((r.headers.get('content-type') ?? '').startsWith(SERIES_BATCH_MEDIA_TYPE)) return decodeSeriesBatch(await r.arrayBuffer());
  return ((await r.json()) as Schemas['SeriesBatch']).items.map(seriesToColumns);
}

/** Series JSON -> columns with NaN for null, t_gps_s included. */
export function seriesToColumns(s: SeriesResponse): Columns {
  const out: Columns = { t_gps_s: s.t_gps_s.map((v) => (v === null ? Number.NaN : v)) };
  for (const [k, v] of Object.entries(s.fields)) out[k] = v.map((x) => (x === null ? Number.NaN : x));
  return out;
}

function seriesQuery(q: SeriesQuery = {}): Record<string, string | number | undefined> {
  return { t0: q.t0, t1: q.t1, max_points: q.max_points, fields: q.fields?.join(',') };
}

export interface RecordingListQuery {
  limit?: number;
  offset?: number;
  sort?: string;
  q?: string;
  tag?: string;
  status?: string;
}

export const api = {
  info: () => request<Info>('GET', '/info'),
  configDefaults: () => request<ConfigDefaults>('GET', '/config/defaults'),
  formats: () => request<{ items: FormatInfo[] }>('GET', '/formats'),

  recordings: (q: RecordingListQuery = {}) => request<Page<Recording>>('GET', '/recordings', undefined, { ...q }),
  recording: (id: string) => request<Recording>('GET', `/recordings/${id}`),
  patchRecording: (id: string, body: Schemas['RecordingUpdate']) => request<Recording>('PATCH', `/recordings/${id}`, body),
  deleteRecording: (id: string) => request<void>('DELETE', `/recordings/${id}`),
  recordingSeries: async (id: string, series: string, q?: SeriesQuery) =>
    requestSeries(`/recordings/${id}/series/${series}`, seriesQuery(q)),
  recordingSeriesColumns: (id: string, series: string) =>
    request<SeriesColumns>('GET', `/recordings/${id}/series/${series}/columns`),

  solutions: (q: { recording_id?: string; status?: string; sort?: string; limit?: number; offset?: number } = {}) =>
    request<Page<Solution>>('GET', '/solutions', undefined, { ...q }),
  solution: (id: string) => request<Solution>('GET', `/solutions/${id}`),
  deleteSolution: (id: string) => request<void>('DELETE', `/solutions/${id}`),
  createSolutions: (recordingId: string, configs: { name?: string; config?: JsonObject }[]) =>
    request<{ items: Solution[] }>('POST', `/recordings/${recordingId}/solutions:batch`, { configs } satisfies Schemas['SolutionBatchCreate']),
  solutionSeries: async (id: string, table: 'series' | 'gps' | 'innovations', q?: SeriesQuery) =>
    requestSeries(`/solutions/${id}/${table}`, seriesQuery(q)),
  solutionSeriesBatch: (id: string, items: SeriesWindowRequest[]) => requestSeriesBatch(`/solutions/${id}/series:batch`, items),
  solutionColumns: (id: string, table: 'series' | 'gps' | 'innovations') =>
    request<SeriesColumns>('GET', `/solutions/${id}/${table}/columns`),
  trajectoryCsvUrl: (id: string, which: 'fused' | 'ins') => url(`/solutions/${id}/trajectory.csv`, { which }),
  trajectoryExportUrl: (id: string, format: 'geojson' | 'kml') => url(`/solutions/${id}/trajectory.${format}`),
  solutionReportUrl: (id: string) => url(`/solutions/${id}/report.html`),
  comparisonReportUrl: (ids: string[], baseline?: string | null) =>
    url('/comparisons/report.html', { solution_ids: ids.join(','), baseline_id: baseline ?? undefined }),

  job: (id: string) => request<Job>('GET', `/jobs/${id}`),
  cancelJob: (id: string) => request<Job>('POST', `/jobs/${id}/cancel`),
  retryJob: (id: string) => request<Job>('POST', `/jobs/${id}/retry`),

  createComparison: (solution_ids: string[], baseline_id?: string) =>
    request<Comparison>('POST', '/comparisons', { solution_ids, baseline_id } satisfies Schemas['ComparisonCreate']),
  comparison: (id: string) => request<Comparison>('GET', `/comparisons/${id}`),

  // --- accounts mode (docs/api.md "Authentication")
  login: async (email: string, password: string) => {
    const r = await request<LoginResult>('POST', '/auth/login', { email, password } satisfies Schemas['LoginBody']);
    authState.csrf = r.csrf_token;
    return r;
  },
  logout: async () => {
    try { await request<void>('POST', '/auth/logout'); } finally { authState.csrf = null; }
  },
  me: () => request<Me>('GET', '/auth/me'),
  tokens: () => request<{ items: ApiToken[] }>('GET', '/auth/tokens'),
  createToken: (name: string, read_only: boolean, expires_in_days: number | null = null) =>
    request<ApiTokenCreated>('POST', '/auth/tokens', { name, read_only, expires_in_days } satisfies Schemas['TokenCreate']),
  revokeToken: (id: string) => request<void>('DELETE', `/auth/tokens/${id}`),
  changePassword: (current_password: string, new_password: string) =>
    request<PasswordChanged>('POST', '/auth/password', { current_password, new_password } satisfies Schemas['PasswordChange']),
  shared: (token: string) => request<SharedObject>('GET', `/shared/${encodeURIComponent(token)}`),
  teams: () => request<{ items: Team[] }>('GET', '/teams'),
  createTeam: (name: string) => request<Team>('POST', '/teams', { name } satisfies Schemas['TeamCreate']),
  invite: (teamId: string, email: string) =>
    request<TeamInvitation>('POST', `/teams/${teamId}/invitations`, { email } satisfies Schemas['InvitationCreate']),
  teamInvitations: (teamId: string) => request<{ items: TeamInvitation[] }>('GET', `/teams/${teamId}/invitations`),
  cancelInvitation: (teamId: string, id: string) => request<void>('DELETE', `/teams/${teamId}/invitations/${id}`),
  myInvitations: () => request<{ items: MyInvitation[] }>('GET', '/invitations'),
  acceptInvitation: (id: string) => request<Team>('POST', `/invitations/${id}/accept`),
  declineInvitation: (id: string) => request<void>('POST', `/invitations/${id}/decline`),
  completeReset: (token: string, new_password: string) =>
    request<PasswordChanged>('POST', '/auth/password-reset', { token, new_password } satisfies Schemas['ResetComplete']),
  shares: (kind: ShareKind, id: string) => request<ShareList>('GET', `/${kind}/${id}/shares`),
  shareWithTeam: (kind: ShareKind, id: string, team_id: string, permission: 'read' | 'write') =>
    request<TeamShare>('POST', `/${kind}/${id}/shares`, { team_id, permission } satisfies Schemas['ShareCreate']),
  unshare: (kind: ShareKind, id: string, shareId: string) => request<void>('DELETE', `/${kind}/${id}/shares/${shareId}`),
  createLink: (kind: ShareKind, id: string) => request<ShareLinkCreated>('POST', `/${kind}/${id}/links`),
  revokeLink: (kind: ShareKind, id: string, linkId: string) => request<void>('DELETE', `/${kind}/${id}/links/${linkId}`),

  // --- sweeps and autotuning
  createSweep: (recordingId: string, name: string, sweep: SweepDoc) =>
    request<Sweep>('POST', `/recordings/${recordingId}/sweeps`, { name, sweep }),
  autotune: (recordingId: string, body: AutotuneRequest) => request<Sweep>('POST', `/recordings/${recordingId}/autotune`, body),
  sweeps: (q: { recording_id?: string; kind?: string; limit?: number; offset?: number } = {}) =>
    request<Page<Sweep>>('GET', '/sweeps', undefined, { ...q }),
  sweep: (id: string) => request<Sweep>('GET', `/sweeps/${id}`),
  deleteSweep: (id: string) => request<void>('DELETE', `/sweeps/${id}`),
  sweepSolutions: (id: string, rows: number[]) => request<{ items: Solution[] }>('POST', `/sweeps/${id}/solutions`, { rows } satisfies Schemas['SweepSolutionsCreate']),
};

export const FINISHED: ReadonlySet<string> = new Set(['succeeded', 'failed', 'cancelled']);

/** Poll a job until it is finished; onUpdate gets each state. */
export async function pollJob(id: string, onUpdate: (j: Job) => void, intervalMs = 700, signal?: AbortSignal): Promise<Job> {
  for (;;) {
    const j = await api.job(id);
    onUpdate(j);
    if (FINISHED.has(j.status)) return j;
    if (signal?.aborted) return j;
    await new Promise((r) => setTimeout(r, intervalMs));
  }
}
