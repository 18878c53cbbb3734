/** One stable colour per solution: the colour follows the solution id, not its list position. */
export const PALETTE = [
  '#1f77b4', '#d62728', '#2ca02c', '#ff7f0e', '#9467bd',
  '#8c564b', '#e377c2', '#17becf', '#bcbd22', '#7f7f7f',
];

/** FNV-1a 32-bit hash of a string (stable across sessions and browsers). */
export function hashId(id: string): number {
  let h = 0x811c9dc5;
  for (let i = 0; i < id.length; i++) {
    h ^= id.charCodeAt(i);
    h = Math.imul(h, 0x01000193) >>> 0;
  }
  return h >>> 0;
}

/**
 * Colours for a set of solution ids: each id prefers PALETTE[hash(id) mod n]; on a clash the next
 * free colour is taken, resolving in sorted id order so the result does not depend on list order.
 */
export function assignColors(ids: ReadonlyArray<string>): Map<string, string> {
  const out = new Map<string, string>();
  const used = new Set<number>();
  const n = PALETTE.length;
  const sorted = [...new Set(ids)].sort();
  for (const id of sorted) {
    let k = hashId(id) % n;
    for (let step = 0; step < n && used.has(k); step++) k = (k + 1) % n;
    used.add(k);
    out.set(id, PALETTE[k] as string);
  }
  return out;
}
