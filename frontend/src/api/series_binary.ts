/**
 * The binary series body (Accept: application/vnd.fieldrun.series): a uint32 LE header length,
 * a JSON header naming the columns and their dtypes ("f8" | "f4"), zero padding to a multiple of
 * 8 bytes, then the columns one after another, little-endian; NaN where JSON has null.
 */
import type { Columns } from '../plots/types';

export const SERIES_MEDIA_TYPE = 'application/vnd.fieldrun.series';

interface Header { n: number; n_total: number; decimated: boolean; columns: { name: string; dtype: 'f8' | 'f4' }[] }

export function decodeSeries(buf: ArrayBuffer): Columns {
  const view = new DataView(buf);
  const hlen = view.getUint32(0, true);
  const header = JSON.parse(new TextDecoder().decode(new Uint8Array(buf, 4, hlen))) as Header;
  let off = 4 + hlen + ((8 - ((4 + hlen) % 8)) % 8);
  const little = new Uint8Array(new Uint16Array([1]).buffer)[0] === 1;
  const out: Columns = {};
  for (const c of header.columns) {
    const size = c.dtype === 'f8' ? 8 : 4;
    let arr: Float64Array | Float32Array;
    if (little) {
      // the body's offsets are multiples of the element size: a view, no copy
      arr = c.dtype === 'f8' ? new Float64Array(buf, off, header.n) : new Float32Array(buf, off, header.n);
    } else {
      arr = c.dtype === 'f8' ? new Float64Array(header.n) : new Float32Array(header.n);
      for (let i = 0; i < header.n; i++) arr[i] = c.dtype === 'f8' ? view.getFloat64(off + 8 * i, true) : view.getFloat32(off + 4 * i, true);
    }
    out[c.name] = Array.from(arr);
    off += size * header.n;
  }
  if (off !== buf.byteLength) throw new Error(`series body: ${buf.byteLength - off} bytes after the columns`);
  return out;
}
