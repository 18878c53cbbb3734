import { describe, expect, it } from 'vitest';
import { hashWithRange, rangeFromQuery, unionRange, valueAt, xRangeFromRelayout } from '../src/ui/timewindow';

describe('linked time axes', () => {
  it('keeps the zoom window in the URL', () => {
    expect(hashWithRange('#/solutions/ab?x=1', [300, 400.12345])).toBe('#/solutions/ab?x=1&t=300,400.123');
    expect(hashWithRange('#/compare?ids=a,b&t=1,2', null)).toBe('#/compare?ids=a,b');
    expect(rangeFromQuery(new URLSearchParams('t=300,400'))).toEqual([300, 400]);
    expect(rangeFromQuery(new URLSearchParams('t=400,300'))).toBeNull();
    expect(rangeFromQuery(new URLSearchParams('t=abc'))).toBeNull();
  });

  it('starts every plot on the union of their data; reads values under the cursor', () => {
    expect(unionRange([[0, 5, Number.NaN], [-2, 3], []])).toEqual([-2, 5]);
    expect(unionRange([[]])).toBeNull();
    expect(valueAt([0, 1, 2, 3], [10, 11, 12, 13], 1.4)).toBe(11);
    expect(valueAt([0, 1, 2, 3], [10, 11, 12, 13], 1.6)).toBe(12);
    expect(valueAt([0, 1], [10, 11], 5)).toBeNaN();
    expect(xRangeFromRelayout({ 'xaxis.range[0]': 1, 'xaxis.range[1]': 2 })).toEqual([1, 2]);
    expect(xRangeFromRelayout({ 'xaxis.autorange': true })).toBeNull();
    expect(xRangeFromRelayout({ 'yaxis.range[0]': 1 })).toBeUndefined();
  });
});
