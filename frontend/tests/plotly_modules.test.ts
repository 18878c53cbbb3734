import { describe, expect, it } from 'vitest';
import { missingTraces } from '../src/lib/plotly';
import { glTrace, GL_MIN_POINTS } from '../src/plots/traces';

const xs = (n: number) => Array.from({ length: n }, (_, i) => i);

describe('plotly trace modules fetched on demand', () => {
  it('the SVG scatter traces need nothing beyond the core', () => {
    const small = glTrace('fused', xs(100), xs(100), { color: '#000' });
    expect(missingTraces([small, { type: 'scatter' }, {}])).toEqual([]);
  });

  it('a trace of GL_MIN_POINTS points asks for scattergl, once however many traces have it', () => {
    const big = glTrace('fused', xs(GL_MIN_POINTS), xs(GL_MIN_POINTS), { color: '#000' });
    expect(missingTraces([big, big, { type: 'scatter' }])).toEqual(['scattergl']);
  });

  it('a registered module is not asked for again', () => {
    expect(missingTraces([{ type: 'scattergl' }, { type: 'parcoords' }], new Set(['scatter', 'scattergl']))).toEqual(['parcoords']);
  });

  it('trace types that no module here provides are left to plotly (it reports them)', () => {
    expect(missingTraces([{ type: 'scatter3d' }])).toEqual([]);
  });
});
