/**
 * The binary series body (Accept: application/vnd.fieldrun.series): a uint32 LE header length,
 * a JSON header naming the columns and their dtypes ("f8" | "f4"), zero padding to a multiple of
 * 8 bytes, then the columns one after another, little-endian; NaN where JSON has null.
 *
 * The batch body (Accept: application/vnd.fieldrun.series-batch): a uint32 LE item count and
 * 4 zero bytes, then per item a uint32 LE length, 4 zero bytes, that many bytes of a series body
 * and zero padding to a multiple of 8 (every item starts 8-aligned: its columns are read in place).
 */
import type { Columns } from '../plots/types';

export const SERIES_MEDIA_TYPE = 'application/vnd.fieldrun.series';
export const SERIES_BATCH_MEDIA_TYPE = 'application/vnd.fieldrun.series-batch';

interface Header { n: number; n_total: number; decimated: boolean; columns: { name: string; dtype: 'f8' | 'f4' }[] }

/** One series body: the whole buffer, or `length` bytes from `start` (a multiple of 8). */
export function decodeSeries(buf: ArrayBuffer, start = 0, length = buf.byteLength - start): Columns {
  const view = new DataView(buf);
  const end = start + length;
  const hlen = view.getUint32(start, true);
  const header = JSON.parse(new TextDecoder().decode(new Uint8Array(buf, start + 4, hlen))) as Header;
  let off = start + 4 + hlen + ((8 - ((4 + hlen) % 8)) % 8);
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
  if (off !== end) throw new Error(`series body: ${end - off} bytes after the columns`);
  return out;
}

/** The items of a batch body, in request order. */
export function decodeSeriesBatch(buf: ArrayBuffer): Columns[] {
  const view = new DataView(buf);
  const k = view.getUint32(0, true);
  const out: Columns[] = [];
  let off = 8;
  for (let i = 0; i < k; i++) {
    if (off + 8 > buf.byteLength) throw new Error(`series batch: ends before item ${i}`);
    const n = view.getUint32(off, true);
    off += 8;
    out.push(decodeSeries(buf, off, n));
    off += n + ((8 - (n % 8)) % 8);
  }
  if (off !== buf.byteLength) throw new Error(`series batch: ${buf.byteLength - off} bytes after the items`);
  return out;
}
