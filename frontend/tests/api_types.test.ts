/**
 * The API types against the OpenAPI document of the backend (src/api/openapi.json).
 *
 * Part of this file is checked by `tsc --noEmit` (npm run build / typecheck), not by vitest:
 * the `Assignable` lines fail to compile when a hand-written type drifts from the generated one.
 * At run time it checks that schema.d.ts was regenerated from the current openapi.json and that
 * every field the client refines by hand still exists in the document.
 * (Whether openapi.json matches the backend is tests/backend/test_openapi_snapshot.py.)
 */
import { readFileSync } from 'node:fs';
import { describe, expect, it } from 'vitest';
import type {
  ApiToken, ApiTokenCreated, AutotuneRequest, Comparison, Job, Page, Recording, Schemas,
  SharedObject, Solution, Sweep, SweepDoc,
} from '../src/api/types';

const apiDir = new URL('../src/api/', import.meta.url);
const doc = JSON.parse(readFileSync(new URL('openapi.json', apiDir), 'utf8')) as {
  components: { schemas: Record<string, { properties?: Record<string, unknown>; required?: string[] }> };
};
const schemaDts = readFileSync(new URL('schema.d.ts', apiDir), 'utf8');

// ---- compile-time checks (tsc): A must be assignable to B
type Assignable<A extends B, B> = A;
type Expect<T extends true> = T;
type Equal<A, B> = [A] extends [B] ? ([B] extends [A] ? true : false) : false;
export type TypeChecks = [
  // every narrowed response type is still a valid value of the generated schema
  Assignable<Recording, Schemas['RecordingPublic']>,
  Assignable<Solution, Schemas['SolutionPublic']>,
  Assignable<Job, Schemas['JobPublic']>,
  Assignable<Comparison, Schemas['ComparisonPublic']>,
  Assignable<Sweep, Schemas['SweepPublic']>,
  Assignable<SharedObject, Schemas['SharedObject']>,
  // the generic Page<T> is the shape of the generated Page_<Item>_ schemas
  Expect<Equal<Page<Schemas['RecordingPublic']>, Schemas['Page_RecordingPublic_']>>,
  Expect<Equal<Page<Schemas['SolutionPublic']>, Schemas['Page_SolutionPublic_']>>,
  Expect<Equal<Page<Schemas['SweepPublic']>, Schemas['Page_SweepPublic_']>>,
  Expect<Equal<ApiToken, Schemas['TokenPublic']>>,
  Expect<Equal<ApiTokenCreated, Schemas['TokenCreated']>>,
  // hand-written request bodies: each field is accepted by the generated request schema
  Assignable<AutotuneRequest, Partial<Schemas['AutotuneCreate']>>,
  Assignable<{ name: string; sweep: SweepDoc & Record<string, unknown> }, Schemas['SweepCreate']>,
];

/** Fields that src/api/types.ts replaces with narrower hand-written types (Narrow<...>). */
const REFINED: Record<string, string[]> = {
  ErrorDetail: ['file', 'line', 'epoch', 'field'],
  ErrorBody: ['details'],
  JobPublic: ['error'],
  RecordingPublic: ['report', 'error', 'job'],
  SolutionPublic: ['config', 'metrics', 'error', 'job'],
  ConfigDefaults: ['config'],
  ComparisonSolution: ['config', 'metrics'],
  ComparisonPublic: ['solutions', 'config_differences'],
  Me: ['via'],
  SharedObject: ['object_type', 'recording', 'solution', 'comparison'],
  SweepPublic: ['spec', 'summary', 'result', 'job'],
};

describe('generated API types', () => {
  it('schema.d.ts has every schema of openapi.json (else run `npm run gen:api`)', () => {
    const names = Object.keys(doc.components.schemas);
    expect(names.length).toBeGreaterThan(20);
    // objects are `Name: {`, enums (JobKind) `Name: "a" | "b"`
    const missing = names.filter((n) => !new RegExp(`^\\s{8}${n}: [{"]`, 'm').test(schemaDts));
    expect(missing, 'schema.d.ts is older than openapi.json: run `npm run gen:api`').toEqual([]);
    // and no schema that the document no longer has
    const start = schemaDts.indexOf('export interface components');
    const block = schemaDts.slice(start, schemaDts.indexOf('    responses: never;', start));
    const declared = [...block.matchAll(/^ {8}([A-Za-z_][A-Za-z0-9_]*): \{/gm)].map((m) => m[1]);
    expect(declared.filter((n) => !names.includes(n!))).toEqual([]);
  });

  it('every hand-refined field still exists in the OpenAPI document', () => {
    for (const [schema, fields] of Object.entries(REFINED)) {
      const props = doc.components.schemas[schema]?.properties;
      expect(props, `schema ${schema} missing from openapi.json`).toBeDefined();
      for (const f of fields) expect(Object.keys(props!), `${schema}.${f}`).toContain(f);
    }
  });

  it('the listing endpoints answer the generated Page schemas', () => {
    const paths = (doc as unknown as { paths: Record<string, Record<string, { responses: Record<string, { content?: Record<string, { schema?: { $ref?: string } }> }> }>> }).paths;
    const ref = (p: string) => paths[p]?.get?.responses['200']?.content?.['application/json']?.schema?.$ref;
    expect(ref('/api/v1/recordings')).toBe('#/components/schemas/Page_RecordingPublic_');
    expect(ref('/api/v1/solutions')).toBe('#/components/schemas/Page_SolutionPublic_');
    expect(ref('/api/v1/sweeps')).toBe('#/components/schemas/Page_SweepPublic_');
    expect(ref('/api/v1/recordings/{rec_id}')).toBe('#/components/schemas/RecordingPublic');
  });
});
