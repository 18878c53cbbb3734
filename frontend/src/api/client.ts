/** Typed client of the REST API under /api/v1 (same origin). */
import type { Columns } from '../plots/types';
import type {
  ApiErrorBody, Comparison, ConfigDefaults, Info, Job, JsonObject, Page, Recording,
  SeriesQuery, SeriesResponse, Solution,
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

async function request<T>(method: string, path: string, body?: unknown, query?: Record<string, string | number | undefined | null>): Promise<T> {
  const init: RequestInit = { method, headers: { Accept: 'application/json' } };
  if (body !== undefined) {
    init.body = JSON.stringify(body);
    init.headers = { ...init.headers, 'Content-Type': 'application/json' };
  }
  const r = await fetch(url(path, query), init);
  const text = await r.text();
  if (!r.ok) throw new ApiError(r.status, parseErrorBody(r.status, text));
  return (text ? JSON.parse(text) : undefined) as T;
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

  recordings: (q: RecordingListQuery = {}) => request<Page<Recording>>('GET', '/recordings', undefined, { ...q }),
  recording: (id: string) => request<Recording>('GET', `/recordings/${id}`),
  patchRecording: (id: string, body: { name?: string; tags?: string[] }) => request<Recording>('PATCH', `/recordings/${id}`, body),
  deleteRecording: (id: string) => request<void>('DELETE', `/recordings/${id}`),
  recordingSeries: async (id: string, series: string, q?: SeriesQuery) =>
    seriesToColumns(await request<SeriesResponse>('GET', `/recordings/${id}/series/${series}`, undefined, seriesQuery(q))),
  recordingSeriesColumns: (id: string, series: string) =>
    request<{ columns: string[]; n_rows: number }>('GET', `/recordings/${id}/series/${series}/columns`),

  solutions: (q: { recording_id?: string; status?: string; sort?: string; limit?: number; offset?: number } = {}) =>
    request<Page<Solution>>('GET', '/solutions', undefined, { ...q }),
  solution: (id: string) => request<Solution>('GET', `/solutions/${id}`),
  deleteSolution: (id: string) => request<void>('DELETE', `/solutions/${id}`),
  createSolutions: (recordingId: string, configs: { name?: string; config?: JsonObject }[]) =>
    request<{ items: Solution[] }>('POST', `/recordings/${recordingId}/solutions:batch`, { configs }),
  solutionSeries: async (id: string, table: 'series' | 'gps' | 'innovations', q?: SeriesQuery) =>
    seriesToColumns(await request<SeriesResponse>('GET', `/solutions/${id}/${table}`, undefined, seriesQuery(q))),
  trajectoryCsvUrl: (id: string, which: 'fused' | 'ins') => url(`/solutions/${id}/trajectory.csv`, { which }),

  job: (id: string) => request<Job>('GET', `/jobs/${id}`),
  cancelJob: (id: string) => request<Job>('POST', `/jobs/${id}/cancel`),
  retryJob: (id: string) => request<Job>('POST', `/jobs/${id}/retry`),

  createComparison: (solution_ids: string[], baseline_id?: string) =>
    request<Comparison>('POST', '/comparisons', { solution_ids, baseline_id }),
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
