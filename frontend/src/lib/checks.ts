/**
 * What the processing says about its own result, for the top of the recording and solution
 * pages: the warnings of the self-checks (each with its number), how the filter was aligned and
 * when it converged, what the scores cover, and whether the IMU made the GNSS-only track worse.
 * Pure functions over the report / metrics JSON.
 */
import type { Json } from '../api/types';

type Obj = Record<string, Json>;
const obj = (v: Json | undefined): Obj => (v && typeof v === 'object' && !Array.isArray(v) ? (v as Obj) : {});
const arr = (v: Json | undefined): Json[] => (Array.isArray(v) ? v : []);
const num = (v: Json | undefined): number | null => (typeof v === 'number' && Number.isFinite(v) ? v : null);
const fix = (v: number, d: number): string => v.toFixed(d);
const count = (v: number): string => Math.round(v).toLocaleString('en-US');

export interface Warning {
  code: string;
  message: string;
  /** 'bad': the result is worse than the GNSS alone (shown in red); 'warn' otherwise */
  level: 'bad' | 'warn';
}

function warningsOf(list: Json | undefined): Warning[] {
  return arr(list).map((w) => {
    const o = obj(w);
    const msg = typeof o.message === 'string' ? o.message : typeof w === 'string' ? w : JSON.stringify(w);
    return { code: typeof o.code === 'string' ? o.code : 'warning', message: msg, level: 'warn' as const };
  });
}

/** The GNSS-only comparisons of a solution whose IMU made the track worse (ratio > 1). */
export function worseThanGnss(metrics: Json | undefined): Warning[] {
  const out: Warning[] = [];
  for (const [est, b] of Object.entries(obj(obj(obj(metrics).self_checks).gnss_baseline))) {
    const o = obj(b);
    const r = num(o.ratio);
    const rms = num(o.rms_m);
    const base = num(o.baseline_rms_m);
    if (r !== null && r > 1 && rms !== null && base !== null)
      out.push({
        code: 'worse_than_gnss', level: 'bad',
        message: `${est}: ${fix(rms, 3)} m RMS at the withheld epochs, worse than the GNSS alone ` +
          `(${typeof o.baseline === 'string' ? o.baseline : 'GNSS only'}: ${fix(base, 3)} m)`,
      });
  }
  return out;
}

/** Every warning of a solution: worse than GNSS first, then the self-checks' and alignment's. */
export function solutionWarnings(metrics: Json | undefined): Warning[] {
  const m = obj(metrics);
  const seen = new Set<string>();
  const out: Warning[] = [];
  for (const w of [...worseThanGnss(metrics), ...warningsOf(obj(m.self_checks).warnings),
    ...warningsOf(obj(m.alignment).warnings), ...warningsOf(m.warnings)]) {
    const key = `${w.code}:${w.message}`;
    if (!seen.has(key)) { seen.add(key); out.push(w); }
  }
  return out;
}

/** Warnings of a recording's processing report (IMU logs: readers, platform, time offset). */
export function recordingWarnings(report: Json | undefined): Warning[] {
  const r = obj(report);
  return [...warningsOf(r.warnings), ...warningsOf(obj(r.calibration).warnings)];
}

/** "at 1,318 carrier-phase fixed epochs; 65 s of outages not scored (no reference)". */
export function coverageText(coverage: Json | undefined): string | null {
  const c = obj(coverage);
  const n = num(c.scored_epochs);
  const parts: string[] = [];
  if (n !== null) parts.push(`at ${count(n)} ${String(c.reference ?? 'reference').replace(/_/g, '-')}`);
  const unscored = Object.entries(obj(c.unscored_s))
    .map(([k, v]) => [k.replace(/_/g, ' '), num(v)] as const)
    .filter((kv): kv is readonly [string, number] => kv[1] !== null && kv[1] >= 0.5)
    .map(([k, v]) => `${count(v)} s of ${k}`);
  if (unscored.length) parts.push(`${unscored.join(', ')} not scored (no reference)`);
  return parts.length ? parts.join('; ') : null;
}

/** How the filter was aligned and when it converged, in one line. */
export function alignmentText(metrics: Json | undefined): string | null {
  const a = obj(obj(metrics).alignment);
  if (!Object.keys(a).length) return null;
  const parts: string[] = [];
  if (typeof a.mode === 'string') parts.push(a.mode === 'rest' ? 'aligned at rest' : `aligned ${a.mode.replace(/_/g, ' ')}`);
  if (typeof a.source === 'string') parts.push(a.source);
  const conv = obj(a.convergence);
  const after = num(conv.after_alignment_s);
  if (after !== null) parts.push(`converged ${fix(after, 1)} s after the alignment`);
  else if (Object.keys(conv).length) parts.push('not converged');
  return parts.join(', ');
}
