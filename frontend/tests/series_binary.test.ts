import { describe, expect, it } from 'vitest';
import { decodeSeries, decodeSeriesBatch } from '../src/api/series_binary';

/** The body as backend/series_view.py writes it: header length, JSON header, padding, columns. */
function body(t: number[], cols: Record<string, number[]>): ArrayBuffer {
  const header = new TextEncoder().encode(JSON.stringify({
    n: t.length, n_total: t.length, decimated: false,
    columns: [{ name: 't_gps_s', dtype: 'f8' }, ...Object.keys(cols).map((name) => ({ name, dtype: 'f4' }))],
  }));
  const pad = (8 - ((4 + header.length) % 8)) % 8;
  const size = 4 + header.length + pad + 8 * t.length + 4 * t.length * Object.keys(cols).length;
  const buf = new ArrayBuffer(size);
  const dv = new DataView(buf);
  dv.setUint32(0, header.length, true);
  new Uint8Array(buf, 4, header.length).set(header);
  let off = 4 + header.length + pad;
  for (const v of t) { dv.setFloat64(off, v, true); off += 8; }
  for (const c of Object.values(cols)) for (const v of c) { dv.setFloat32(off, v, true); off += 4; }
  return buf;
}

describe('binary series body', () => {
  it('decodes t_gps_s exactly and the columns at float32 precision, NaN kept', () => {
    const t = [579_000_000.01, 579_000_000.02, 579_000_000.03];
    const cols = decodeSeries(body(t, { a: [1.5, Number.NaN, -2.25], b: [0.1, 0.2, 0.3] }));
    expect(cols.t_gps_s).toEqual(t);
    expect(cols.a?.[0]).toBe(1.5);
    expect(Number.isNaN(cols.a?.[1])).toBe(true);
    expect(cols.a?.[2]).toBe(-2.25);
    expect(cols.b?.[0]).toBe(Math.fround(0.1));
    expect(Object.keys(cols)).toEqual(['t_gps_s', 'a', 'b']);
  });

  it('refuses a body with bytes after its columns', () => {
    const b = body([1], { a: [2] });
    const longer = new Uint8Array(b.byteLength + 4);
    longer.set(new Uint8Array(b));
    expect(() => decodeSeries(longer.buffer)).toThrow(/bytes after/);
  });
});

/** The batch body as backend/series_view.py writes it: count, then each body with its length, 8-aligned. */
function batch(bodies: ArrayBuffer[]): ArrayBuffer {
  const size = 8 + bodies.reduce((n, b) => n + 8 + b.byteLength + ((8 - (b.byteLength % 8)) % 8), 0);
  const buf = new ArrayBuffer(size);
  const dv = new DataView(buf);
  dv.setUint32(0, bodies.length, true);
  let off = 8;
  for (const b of bodies) {
    dv.setUint32(off, b.byteLength, true);
    new Uint8Array(buf, off + 8, b.byteLength).set(new Uint8Array(b));
    off += 8 + b.byteLength + ((8 - (b.byteLength % 8)) % 8);
  }
  return buf;
}

describe('binary series batch body', () => {
  it('gives every item in order, each read in place from its 8-aligned offset', () => {
    // an odd number of float32 values: the first body's length is not a multiple of 8
    const a = body([1, 2, 3], { x: [0.5, 1.5, 2.5] });
    const b = body([10, 20], { y: [-1, Number.NaN], z: [4, 5] });
    expect(a.byteLength % 8).not.toBe(0);
    const out = decodeSeriesBatch(batch([a, b, a]));
    expect(out).toHaveLength(3);
    expect(out[0]).toEqual({ t_gps_s: [1, 2, 3], x: [0.5, 1.5, 2.5] });
    expect(out[1]?.t_gps_s).toEqual([10, 20]);
    expect(Number.isNaN(out[1]?.y?.[1])).toBe(true);
    expect(out[1]?.z).toEqual([4, 5]);
    expect(out[2]).toEqual(out[0]);
  });

  it('refuses a truncated batch and trailing bytes', () => {
    const full = batch([body([1], { a: [2] })]);
    expect(() => decodeSeriesBatch(full.slice(0, 12))).toThrow();
    const longer = new Uint8Array(full.byteLength + 8);
    longer.set(new Uint8Array(full));
    expect(() => decodeSeriesBatch(longer.buffer)).toThrow(/after the items/);
  });
});
