import { describe, expect, it } from 'vitest';
import { alignmentText, coverageText, recordingWarnings, solutionWarnings, worseThanGnss } from '../src/lib/checks';

// shapes as fusion writes them (metrics.self_checks, metrics.coverage, metrics.alignment)
const metrics = {
  coverage: { reference: 'carrier_phase fixed epochs', scored_epochs: 1318, scored_s: 1300.2,
    unscored_s: { outages: 65.0, float_epochs: 0.2 } },
  self_checks: {
    warnings: [{ code: 'rest_specific_force', message: 'rest specific force 1.05 g, expected 1 g', value: 1.05, limit: 0.03 }],
    gnss_baseline: {
      smoothed: { rms_m: 0.2, baseline_rms_m: 0.75, n_epochs: 400, baseline: 'straight-line interpolation between the used fixes', ratio: 0.27 },
      forward: { rms_m: 12.0, baseline_rms_m: 10.6, n_epochs: 60, baseline: 'constant-velocity extrapolation from the last used fix', ratio: 1.13 },
    },
  },
  alignment: { mode: 'in_motion', source: 'first GPS epoch with a heading', convergence: { after_alignment_s: 12.25 },
    warnings: [{ code: 'rest_specific_force', message: 'rest specific force 1.05 g, expected 1 g' }] },
};

describe('self-checks at the top of the pages', () => {
  it('says in red where the IMU made the GNSS-only track worse, with both numbers', () => {
    const bad = worseThanGnss(metrics);
    expect(bad).toHaveLength(1);
    expect(bad[0]?.level).toBe('bad');
    expect(bad[0]?.message).toContain('12.000 m');
    expect(bad[0]?.message).toContain('10.600 m');
  });
  it('lists the bad one first and each warning once', () => {
    const w = solutionWarnings(metrics);
    expect(w.map((x) => x.code)).toEqual(['worse_than_gnss', 'rest_specific_force']);
  });
  it('has nothing to say about a clean solution', () => {
    expect(solutionWarnings({ self_checks: { warnings: [], gnss_baseline: { smoothed: { rms_m: 0.1, baseline_rms_m: 1, ratio: 0.1 } } } })).toEqual([]);
    expect(solutionWarnings(undefined)).toEqual([]);
  });
  it('states what a score covers and what it does not', () => {
    expect(coverageText(metrics.coverage)).toBe('at 1,318 carrier-phase fixed epochs; 65 s of outages not scored (no reference)');
    expect(coverageText({})).toBeNull();
  });
  it('says how the filter was aligned and when it converged', () => {
    expect(alignmentText(metrics)).toBe('aligned in motion, first GPS epoch with a heading, converged 12.3 s after the alignment');
    expect(alignmentText({ alignment: { mode: 'rest', convergence: { criterion: 'x' } } })).toBe('aligned at rest, not converged');
  });
  it('reads a recording report\'s warnings', () => {
    expect(recordingWarnings({ warnings: [{ code: 'partial_line', message: 'line 1 skipped' }] })[0]?.message).toBe('line 1 skipped');
  });
});
