import { describe, expect, it } from 'vitest';
import { decodeSeries } from '../src/api/series_binary';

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
