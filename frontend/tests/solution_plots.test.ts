import { describe, expect, it } from 'vitest';
import { specToCsv } from '../src/plots/csv';
import {
  componentSpec, errorSpec, fractionInside, headingSpec, innovationSpec, positionAt, sigmaSpec,
  trajectorySpec, type SolutionData,
} from '../src/plots/solution';

const T0 = 579693525;

/** A closed-form run: a circle of radius 40 m at 5 m/s sampled at 25 Hz, GPS at 1 Hz. */
function circleRun(): SolutionData {
  const n = 25 * 60;
  const t: number[] = [];
  const N: number[] = [];
  const E: number[] = [];
  const psi: number[] = [];
  const R = 40;
  const w = 5 / R;
  for (let i = 0; i < n; i++) {
    const ti = i / 25;
    t.push(T0 + ti);
    N.push(R * Math.sin(w * ti));
    E.push(R * (1 - Math.cos(w * ti)));
    psi.push(((w * ti * 180) / Math.PI) % 360);
  }
  const err = N.map((_, i) => 0.1 + 0.001 * i);
  const series = {
    t_gps_s: t, ins_north_m: N.map((v) => v + 1), ins_east_m: E, ins_heading_deg: psi,
    fused_north_m: N, fused_east_m: E, fused_heading_deg: psi,
    sd_north_m: N.map(() => 0.05), sd_east_m: N.map(() => 0.06), sd_v_north_m_s: N.map(() => 0.01),
    sd_v_east_m_s: N.map(() => 0.01), sd_heading_deg: N.map(() => 0.1),
    err_horizontal_m: err, err_north_m: err, err_east_m: err.map(() => 0),
    ref_north_m: N.map(() => Number.NaN), ref_east_m: N.map(() => Number.NaN),
  };
  const k = Array.from({ length: 60 }, (_, i) => i * 25);
  const gps = {
    t_gps_s: k.map((i) => t[i] as number), north_m: k.map((i) => N[i] as number), east_m: k.map((i) => E[i] as number),
    heading_deg: k.map((i) => psi[i] as number), ant1_north_m: k.map((i) => N[i] as number), ant1_east_m: k.map((i) => (E[i] as number) - 0.7),
    ant2_north_m: k.map((i) => N[i] as number), ant2_east_m: k.map((i) => (E[i] as number) + 0.7),
  };
  const innov = k.map((_, j) => (j % 10 === 0 ? 0.5 : 0.01 * Math.sin(j)));
  const innovations = { t_gps_s: gps.t_gps_s, innov_north_m: innov, sd_innov_north_m: k.map(() => 0.05) };
  return { series, gps, innovations, t0_gps_s: T0 };
}

function trace(spec: { data: unknown[] }, name: string): { x: number[]; y: number[]; type: string } {
  const t = spec.data.find((d) => (d as { name?: string }).name === name);
  if (!t) throw new Error(`no trace ${name}`);
  return t as { x: number[]; y: number[]; type: string };
}

describe('solution plots', () => {
  const d = circleRun();

  it('trajectory: east on x, north on y, equal aspect, all sources, cursor last', () => {
    const s = trajectorySpec(d, 'light');
    const fused = trace(s, 'fused (LKF)');
    expect(fused.type).toBe((d.series.fused_east_m ?? []).length >= 5000 ? 'scattergl' : 'scatter');
    expect(fused.x).toBe(d.series.fused_east_m);
    expect(fused.y).toBe(d.series.fused_north_m);
    expect(trace(s, 'GPS centre').x.length).toBe(60);
    expect(trace(s, 'GPS antenna 1').x[0]).toBeCloseTo(-0.7, 12);
    expect(s.layout.yaxis?.scaleanchor).toBe('x');
    expect(s.layout.yaxis?.scaleratio).toBe(1);
    expect((s.data[s.data.length - 1] as { name: string }).name).toBe('_cursor');
    // reference is all NaN here: not drawn
    expect(s.data.some((t) => (t as { name?: string }).name === 'reference')).toBe(false);
  });

  it('time plots use seconds since t0 and carry units on both axes', () => {
    const s = componentSpec(d, 'north', 'dark');
    const f = trace(s, 'fused (LKF)');
    expect(f.x[0]).toBe(0);
    expect(f.x[25]).toBeCloseTo(1, 9);
    expect(JSON.stringify(s.layout.xaxis?.title)).toContain('(s)');
    expect(JSON.stringify(s.layout.yaxis?.title)).toContain('north (m)');
    expect(s.timeAxis).toBe(true);
    expect(trace(s, 'INS').y[0]).toBe(1);
  });

  it('heading plot breaks the line at the 360 -> 0 wrap', () => {
    const s = headingSpec(d, 'light');
    const f = trace(s, 'fused (LKF)');
    // 60 s at w = 0.125 rad/s = 7.16 deg/s -> one wrap at ~50.3 s
    expect(f.y.filter((v) => Number.isNaN(v)).length).toBe(1);
    expect(f.x.length).toBe(d.series.t_gps_s!.length + 1);
  });

  it('sigma plots pick the covariance columns with units', () => {
    const p = sigmaSpec(d, 'position', 'light');
    expect(p.data.length).toBe(2);
    expect(trace(p, 'σ east').y[0]).toBe(0.06);
    expect(JSON.stringify(sigmaSpec(d, 'velocity', 'light').layout.yaxis?.title)).toContain('m/s');
  });

  it('innovations: +-3 sigma band and the fraction inside it', () => {
    const s = innovationSpec(d, 'north_m', 'light');
    expect(s).not.toBeNull();
    const band = trace(s!, '±3σ');
    expect(band.y[0]).toBeCloseTo(0.15, 12);
    // 6 of 60 innovations are 0.5 m > 3 * 0.05 m -> 90 % inside
    expect(fractionInside(d.innovations!.innov_north_m!, d.innovations!.sd_innov_north_m!)).toBeCloseTo(0.9, 12);
    expect(JSON.stringify(s!.layout.title)).toContain('90.0 %');
    expect(innovationSpec(d, 'heading_deg', 'light')).toBeNull();
  });

  it('error plot reports RMS / 95 % / max from the data unless the server gives them', () => {
    const s = errorSpec(d, 'light');
    const title = JSON.stringify(s!.layout.title);
    const max = 0.1 + 0.001 * (25 * 60 - 1);
    expect(title).toContain(`max ${max.toFixed(3)} m`);
    expect(JSON.stringify(errorSpec(d, 'light', { rms: 1.5 })!.layout.title)).toContain('RMS 1.500 m');
  });

  it('positionAt returns the nearest fused sample and null outside the run', () => {
    const p = positionAt(d, 10.01);
    expect(p!.north_m).toBeCloseTo(40 * Math.sin(0.125 * 10), 9);
    expect(positionAt(d, -1)).toBeNull();
    expect(positionAt(d, 1e4)).toBeNull();
  });

  it('CSV export has unit headers, skips helper traces and display gaps', () => {
    const csv = specToCsv(headingSpec(d, 'light'));
    const lines = csv.trim().split('\n');
    expect(lines[0]).toBe('trace,t − t₀ (s),ψ (deg)');
    const fused = lines.filter((l) => l.startsWith('fused (LKF),'));
    expect(fused.length).toBe(d.series.t_gps_s!.length);
    const traj = specToCsv(trajectorySpec(d, 'light'));
    expect(traj).not.toContain('_cursor');
    expect(traj.split('\n')[0]).toBe('trace,east (m),north (m)');
  });
});
