/** Types of the REST API v1, written by hand after docs/api.md. */

export interface ErrorDetail {
  file: string | null;
  line: number | null;
  epoch: string | number | null;
  field: string | null;
  message: string;
}

export interface ApiErrorBody {
  code: string;
  message: string;
  details: ErrorDetail[];
}

export type JobStatus = 'queued' | 'running' | 'succeeded' | 'failed' | 'cancelled';

export interface Job {
  id: string;
  kind: 'process' | 'solve' | 'sweep' | 'autotune';
  target_id: string;
  recording_id: string | null;
  solution_id: string | null;
  status: JobStatus;
  phase: string | null;
  progress: number;
  error: ApiErrorBody | null;
  attempt: number;
  retry_of: string | null;
  cancel_requested: boolean;
  created_at: string;
  started_at: string | null;
  finished_at: string | null;
}

export type RecordingStatus = 'pending' | 'processing' | 'ready' | 'failed';

export interface RecordingFile {
  name: string;
  sha256: string;
  size_bytes: number;
  role: 'run_json' | 'daq' | 'calibration' | 'gps' | 'other';
}

export type Json = null | boolean | number | string | Json[] | { [k: string]: Json };
export type JsonObject = { [k: string]: Json };

export interface Recording {
  id: string;
  name: string;
  tags: string[];
  created_at: string;
  owner_id: string | null;
  status: RecordingStatus;
  bundle_sha256: string;
  duration_s: number | null;
  start_t_gps_s: number | null;
  files: RecordingFile[];
  series: string[];
  report: JsonObject | null;
  error: ApiErrorBody | null;
  job: Job | null;
  n_solutions: number;
}

export interface Metrics {
  horizontal_rms_m?: number | null;
  horizontal_p95_m?: number | null;
  horizontal_max_m?: number | null;
  heading_rms_deg?: number | null;
  velocity_rms_m_s?: number | null;
  ins_horizontal_rms_m?: number | null;
  n_updates?: number | null;
  reference?: string | null;
  outages?: Json[];
  while_driving?: boolean;
  [k: string]: Json | undefined;
}

export interface Solution {
  id: string;
  recording_id: string;
  name: string;
  config: JsonObject;
  code_version: string;
  status: JobStatus;
  metrics: Metrics | null;
  error: ApiErrorBody | null;
  created_at: string;
  job: Job | null;
}

export interface Page<T> {
  items: T[];
  total: number;
  limit: number;
  offset: number;
}

export interface SeriesResponse {
  t_gps_s: (number | null)[];
  fields: Record<string, (number | null)[]>;
  n_total: number;
  decimated: boolean;
}

export interface Info {
  name: string;
  version: string;
  code_version?: string;
  mode: string;
  job_backend?: string;
  max_upload_mb?: number;
}

export interface ConfigDefaults {
  config: JsonObject;
  descriptions: Record<string, string>;
}

export interface ComparisonMetricsRow {
  solution_id: string;
  name: string;
  values: Record<string, number | null>;
  delta_vs_baseline: Record<string, number | null>;
}

export interface Comparison {
  id: string;
  created_at: string;
  baseline_id: string;
  solutions: Pick<Solution, 'id' | 'name' | 'recording_id' | 'status' | 'config' | 'metrics'>[];
  config_differences: Record<string, Record<string, Json>>;
  metrics: { columns: string[]; rows: ComparisonMetricsRow[] };
}

export interface SeriesQuery {
  t0?: number;
  t1?: number;
  max_points?: number;
  fields?: string[];
}

// --- accounts mode
export interface User {
  id: string;
  email: string;
  is_admin: boolean;
  created_at: string;
}

export interface LoginResult {
  user: User;
  csrf_token: string;
  expires_in_s: number;
}

export interface Me {
  mode: string;
  user: User | null;
  via: 'session' | 'token' | 'local' | 'link';
  read_only: boolean;
  link: Json;
}

export interface ApiToken {
  id: string;
  name: string;
  read_only: boolean;
  created_at: string;
  last_used_at: string | null;
  revoked_at: string | null;
}

export interface ApiTokenCreated extends ApiToken {
  token: string;
}

export interface SharedObject {
  object_type: 'recording' | 'solution' | 'comparison';
  recording?: Recording;
  solution?: Solution;
  comparison?: Comparison;
}

// --- sweeps (fusion/tuning.py SweepResult / TuneResult .to_dict())
export type Distribution = { log_uniform: [number, number] } | { uniform: [number, number] } | { int_uniform: [number, number] } | { choice: Json[] };

export interface SweepDoc {
  base?: JsonObject;
  grid?: Record<string, Json[]>;
  random?: Record<string, Distribution>;
  n?: number;
  seed?: number;
}

export interface AutotuneRequest {
  name?: string;
  base?: JsonObject;
  params?: string[];
  bounds?: Record<string, [number, number]>;
  method?: 'Nelder-Mead' | 'L-BFGS-B';
  max_evaluations?: number;
}

export interface SweepRow {
  index: number;
  values: Record<string, Json>;
  config: JsonObject;
  metrics: Record<string, number | null> | null;
  elapsed_s: number;
  error: string | null;
}

export interface SweepResultDoc {
  kind: 'grid' | 'random';
  params: string[];
  metrics: string[];
  metric_goal: Record<string, string | number>;
  reference: string;
  base: JsonObject;
  n_runs: number;
  n_failed: number;
  elapsed_s: number;
  prepare_s: number;
  configs_per_s: number;
  rows: SweepRow[];
}

export interface TuneResultDoc {
  config: JsonObject;
  params: string[];
  values_before: Record<string, number>;
  values: Record<string, number>;
  bounds: Record<string, [number, number]>;
  log_likelihood_before: number | null;
  log_likelihood_after: number | null;
  likelihood: string;
  trace: { values: Record<string, number>; log_likelihood: number | null }[];
  metrics_before: Record<string, number | null>;
  metrics_after: Record<string, number | null>;
  n_evaluations: number;
  elapsed_s: number;
  method: string;
  message: string;
  at_bound: string[];
  notes: string[];
}

export interface Sweep {
  id: string;
  recording_id: string;
  kind: 'sweep' | 'autotune';
  name: string;
  spec: JsonObject;
  n_runs: number | null;
  status: JobStatus;
  summary: JsonObject | null;
  result: SweepResultDoc | TuneResultDoc | null;
  code_version: string;
  created_at: string;
  owner_id: string | null;
  job: Job | null;
}
