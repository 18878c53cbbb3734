import { describe, expect, it } from 'vitest';
import { nextAfterSignIn, parseHash } from '../src/router';
import { tokenExpiry } from '../src/views/auth';

describe('accounts routes', () => {
  it('routes the one-time reset link and the invitations page', () => {
    const r = parseHash('#/reset?token=abc_DEF-123');
    expect(r.name).toBe('reset');
    expect(r.query.get('token')).toBe('abc_DEF-123');
    expect(parseHash('#/auth/invitations').name).toBe('invitations');
    expect(parseHash('#/reset/extra').name).toBe('notfound');
  });

  it('never returns to a reset link after signing in (its secret is spent)', () => {
    expect(nextAfterSignIn(new URLSearchParams({ next: '#/reset?token=x' }))).toBe('#/');
    expect(nextAfterSignIn(new URLSearchParams({ next: '#/auth/invitations' }))).toBe('#/auth/invitations');
  });
});

describe('token expiry', () => {
  const now = Date.parse('2026-12-17T07:00:00Z');
  it('says never, the date, or expired', () => {
    expect(tokenExpiry({ expires_at: null }, now)).toBe('never');
    expect(tokenExpiry({ expires_at: '2027-03-17T07:00:00Z' }, now)).toBe('2027-03-17 07:00:00 UTC');
    expect(tokenExpiry({ expires_at: '2026-12-16T07:00:00Z' }, now)).toBe('expired 2026-12-16 07:00:00 UTC');
  });
});
