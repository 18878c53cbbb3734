/**
 * Per-file progress of one multipart upload. The browser reports only the bytes sent of the whole
 * body; the parts go in FormData order, so file i is done when the (overhead-scaled) count passes
 * the sum of the sizes before it plus its own.
 */
export function perFileProgress(sizes: ReadonlyArray<number>, loaded: number, total: number): number[] {
  const sum = sizes.reduce((a, b) => a + b, 0);
  const scaled = total > 0 ? (loaded / total) * sum : 0;
  let offset = 0;
  return sizes.map((size) => {
    const f = size > 0 ? (scaled - offset) / size : scaled >= offset ? 1 : 0;
    offset += size;
    return Math.min(1, Math.max(0, f));
  });
}
