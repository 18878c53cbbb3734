import { describe, expect, it } from 'vitest';
import { authHeaders, cookieValue } from '../src/api/client';
import type { SweepResultDoc, SweepRow, TuneResultDoc } from '../src/api/types';
import {
  buildSweepDoc, gridSize, isTuneResult, numericKeys, parcoordsDimensions, parseValueList, sortRows,
  tuneRows, valueAt,
} from '../src/lib/sweep';
import { specToCsv } from '../src/plots/csv';
import { parcoordsSpec } from '../src/plots/sweep';
import { missingTraces } from '../src/lib/plotly';
import { nextAfterSignIn, parseHash } from '../src/router';
import { sharedLinkUrl } from '../src/views/sharing';

describe('credentials', () => {
  it('reads a cookie by exact name and decodes it', () => {
    const c = 'theme=dark; fr_csrf_old=x; fr_csrf=ab%2Fcd ; other=1';
    expect(cookieValue(c, 'fr_csrf')).toBe('ab/cd');
    expect(cookieValue(c, 'fr_csrf_old')).toBe('x');
    expect(cookieValue(c, 'missing')).toBeNull();
    expect(cookieValue('', 'fr_csrf')).toBeNull();
  });

  it('sends X-CSRF-Token on unsafe methods only, preferring the login answer over the cookie', () => {
    const st = { csrf: 'fromlogin', shareToken: null };
    expect(authHeaders('GET', st, 'fr_csrf=cookie')).toEqual({});
    expect(authHeaders('post', st, 'fr_csrf=cookie')).toEqual({ 'X-CSRF-Token': 'fromlogin' });
    expect(authHeaders('DELETE', { csrf: null, shareToken: null }, 'fr_csrf=cookie')).toEqual({ 'X-CSRF-Token': 'cookie' });
    expect(authHeaders('PATCH', { csrf: null, shareToken: null }, '')).toEqual({});
  });

  it('sends X-Share-Token on every request of a shared link', () => {
    expect(authHeaders('GET', { csrf: null, shareToken: 'tok' })).toEqual({ 'X-Share-Token': 'tok' });
  });
});

describe('routes', () => {
  it('builds the shared-link address the router opens', () => {
    const url = sharedLinkUrl('Ab_-9x', 'https://nav.example/app/#/recordings/1');
    expect(url).toBe('https://nav.example/app/#/shared/Ab_-9x');
    const r = parseHash(url.slice(url.indexOf('#')));
    expect([r.name, r.id]).toEqual(['shared', 'Ab_-9x']);
  });

  it('parses sign-in, tokens, shared links and sweeps', () => {
    expect(parseHash('#/signin?next=%23%2Frecordings%2Fab').name).toBe('signin');
    expect(parseHash('#/auth/tokens').name).toBe('tokens');
    const s = parseHash('#/shared/Ab_-9x');
    expect([s.name, s.id, s.sub]).toEqual(['shared', 'Ab_-9x', undefined]);
    const ss = parseHash('#/shared/Ab_-9x/solutions/c0ff');
    expect([ss.name, ss.id, ss.sub]).toEqual(['shared', 'Ab_-9x', 'c0ff']);
    expect(parseHash('#/shared/bad<token>').name).toBe('notfound');
    expect(parseHash('#/shared/t/recordings/x').name).toBe('notfound');
    expect(parseHash('#/sweeps/5a5a').id).toBe('5a5a');
  });

  it('returns to the page of the 401 after signing in, never to an outside or sign-in target', () => {
    const q = parseHash('#/signin?next=' + encodeURIComponent('#/recordings/ab?x=1')).query;
    expect(nextAfterSignIn(q)).toBe('#/recordings/ab?x=1');
    expect(nextAfterSignIn(new URLSearchParams('next=https://evil.example/'))).toBe('#/');
    expect(nextAfterSignIn(new URLSearchParams('next=%23%2Fsignin'))).toBe('#/');
    expect(nextAfterSignIn(new URLSearchParams())).toBe('#/');
  });
});

const CONFIG = { model: 'paper_lkf', smoother: false, update: { every_s: 1.0 }, observations: ['position'],
  noise: { q_position_m: 5.0, r_position_m: 0.01 } };

describe('sweep form', () => {
  it('lists numeric dotted keys (not booleans, strings or lists) and reads them back', () => {
    expect(numericKeys(CONFIG)).toEqual(['noise.q_position_m', 'noise.r_position_m', 'update.every_s']);
    expect(valueAt(CONFIG, 'noise.q_position_m')).toBe(5);
    expect(valueAt(CONFIG, 'noise.nope')).toBeUndefined();
    expect(valueAt(CONFIG, 'model.x')).toBeUndefined();
  });

  it('parses value lists: numbers, words, JSON lists; rejects junk', () => {
    expect(parseValueList('0.1, 1 ;5')).toEqual([0.1, 1, 5]);
    expect(parseValueList('1e-3 true closed')).toEqual([0.001, true, 'closed']);
    expect(parseValueList('[["position"], ["position", "heading"]]')).toEqual([['position'], ['position', 'heading']]);
    expect(() => parseValueList('')).toThrow(/at least one/);
    expect(() => parseValueList('1, 2x')).toThrow(/2x/);
    expect(() => parseValueList('[1,')).toThrow(/JSON/);
  });

  it('builds grid and random documents as fusion.tuning.space expects', () => {
    const e = [{ key: 'noise.q_position_m', values: [0.1, 1, 5] }, { key: 'update.every_s', values: [1, 4] }];
    expect(gridSize(e)).toBe(6);
    expect(gridSize([])).toBe(0);
    expect(buildSweepDoc({}, e, 'grid')).toEqual({ base: {}, grid: { 'noise.q_position_m': [0.1, 1, 5], 'update.every_s': [1, 4] } });
    const r = buildSweepDoc({ smoother: true }, [
      { key: 'noise.q_position_m', values: [10, 0.01], dist: 'log_uniform' },
      { key: 'noise.r_position_m', values: [0.005, 0.05], dist: 'uniform' },
      { key: 'update.every_s', values: [1, 4], dist: 'choice' },
    ], 'random', 50, 3);
    expect(r).toEqual({ base: { smoother: true }, n: 50, seed: 3, random: {
      'noise.q_position_m': { log_uniform: [0.01, 10] }, 'noise.r_position_m': { uniform: [0.005, 0.05] }, 'update.every_s': { choice: [1, 4] } } });
    expect(() => buildSweepDoc({}, [e[0]!, e[0]!], 'grid')).toThrow(/twice/);
    expect(() => buildSweepDoc({}, [], 'grid')).toThrow(/at least one/);
    expect(() => buildSweepDoc({}, [{ key: 'a', values: [0, 1], dist: 'log_uniform' }], 'random', 5)).toThrow(/lo > 0/);
    expect(() => buildSweepDoc({}, [{ key: 'a', values: [1], dist: 'uniform' }], 'random', 5)).toThrow(/two numbers/);
    expect(() => buildSweepDoc({}, e, 'random', 0)).toThrow(/n must/);
  });
});

function row(index: number, q: number, obs: string[], rms: number | null, failed = false): SweepRow {
  return { index, values: { 'noise.q_position_m': q, observations: obs }, config: {},
    metrics: failed ? null : { horizontal_rms_m: rms, heading_rms_deg: 1 + index, within_2_sigma: 0.9, nis_mean_over_dof: null },
    elapsed_s: 0.1, error: failed ? 'diverged' : null };
}

const RESULT: SweepResultDoc = {
  kind: 'grid', params: ['noise.q_position_m', 'observations'], metrics: ['horizontal_rms_m', 'heading_rms_deg', 'within_2_sigma', 'nis_mean_over_dof'],
  metric_goal: {}, reference: 'truth', base: {}, n_runs: 4, n_failed: 1, elapsed_s: 1, prepare_s: 0.5, configs_per_s: 8,
  rows: [row(0, 0.1, ['position'], 0.5), row(1, 100, ['position', 'heading'], null), row(2, 1, ['position'], 0.2), row(3, 10, ['position'], null, true)],
};

describe('sweep page', () => {
  it('sorts by a metric with missing values last in both directions, ties by index', () => {
    expect(sortRows(RESULT.rows, 'metrics.horizontal_rms_m').map((r) => r.index)).toEqual([2, 0, 1, 3]);
    expect(sortRows(RESULT.rows, 'metrics.horizontal_rms_m', true).map((r) => r.index)).toEqual([0, 2, 1, 3]);
    expect(sortRows(RESULT.rows, 'values.noise.q_position_m', true).map((r) => r.index)).toEqual([1, 3, 2, 0]);
    expect(sortRows(RESULT.rows, 'metrics.nis_mean_over_dof').map((r) => r.index)).toEqual([0, 1, 2, 3]);
  });

  it('parallel coordinates: log axis for a key spanning decades, categories for lists, failed rows dropped', () => {
    const { dims, rows } = parcoordsDimensions(RESULT);
    expect(rows.map((r) => r.index)).toEqual([0, 1, 2]);
    const q = dims[0]!;
    expect(q.log).toBe(true);
    expect(q.values.map((v) => Math.round(v * 1e9) / 1e9)).toEqual([-1, 2, 0]);
    expect(q.ticktext).toEqual(['0.1', '1', '100']);
    const obs = dims[1]!;
    expect(obs.ticktext).toEqual(['["position","heading"]', '["position"]']);
    expect(obs.values).toEqual([1, 0, 1]);
    // nis_mean_over_dof is null everywhere: no axis
    expect(dims.map((d) => d.label)).toEqual(['noise.q_position_m (log)', 'observations', 'horizontal_rms_m', 'heading_rms_deg', 'within_2_sigma']);
    expect(dims[2]!.values[1]).toBeNaN();
    const spec = parcoordsSpec(RESULT, 'dark')!;
    const t = spec.data[0] as unknown as { type: string; dimensions: unknown[]; line: { color: number[] } };
    expect(t.type).toBe('parcoords');
    expect(t.dimensions).toHaveLength(5);
    expect(t.line.color[2]).toBe(0.2);
    // parcoords is outside plotly's core: the plot asks for its module before drawing
    expect(missingTraces(spec.data as { type?: string }[])).toEqual(['parcoords']);
    expect(parcoordsSpec({ ...RESULT, rows: [RESULT.rows[3]!] }, 'light')).toBeNull();
    const csv = specToCsv(spec).trim().split('\n');
    expect(csv[0]).toBe('noise.q_position_m (log10),observations,horizontal_rms_m,heading_rms_deg,within_2_sigma');
    expect(csv).toHaveLength(4);
    expect(csv[3]).toBe('0,1,0.2,3,0.9');
  });

  it('tune rows: before, found, ratio, bounds, at a bound', () => {
    const t: TuneResultDoc = {
      config: {}, params: ['noise.q_position_m', 'noise.r_position_m'], values_before: { 'noise.q_position_m': 5, 'noise.r_position_m': 0.01 },
      values: { 'noise.q_position_m': 0.5, 'noise.r_position_m': 0.03 }, bounds: { 'noise.q_position_m': [5e-5, 5000], 'noise.r_position_m': [1e-7, 0.03] },
      log_likelihood_before: -900, log_likelihood_after: -850, likelihood: 'full', trace: [], metrics_before: {}, metrics_after: {},
      n_evaluations: 40, elapsed_s: 3, method: 'Nelder-Mead', message: 'ok', at_bound: ['noise.r_position_m'], notes: [],
    };
    expect(isTuneResult(t)).toBe(true);
    expect(isTuneResult(RESULT)).toBe(false);
    const r = tuneRows(t);
    expect(r[0]).toMatchObject({ key: 'noise.q_position_m', before: 5, found: 0.5, atBound: false });
    expect(r[0]!.ratio).toBeCloseTo(0.1, 12);
    expect(r[1]).toMatchObject({ bounds: [1e-7, 0.03], atBound: true });
    expect(r[1]!.ratio).toBeCloseTo(3, 12);
  });
});
