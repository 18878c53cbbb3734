/** Accounts mode: sign-in page, sign-out, API tokens (docs/api.md "Authentication"). */
import { api } from '../api/client';
import type { ApiToken, MyInvitation } from '../api/types';
import { nextAfterSignIn } from '../router';
import { clear, fmtDate, h } from '../ui/dom';
import { errorOf, section, showError } from './common';

export function signInView(root: HTMLElement, query: URLSearchParams, onSignedIn: () => void): void {
  const email = h('input', { type: 'email', id: 'signin-email', autocomplete: 'username', required: true });
  const password = h('input', { type: 'password', id: 'signin-password', autocomplete: 'current-password', required: true });
  const msg = h('div', { id: 'signin-error', 'aria-live': 'polite' });
  const submit = h('button', { type: 'submit', id: 'signin-submit' }, 'Sign in');
  const form = h('form', { class: 'card signin', id: 'signin-form' },
    h('div', { class: 'field' }, h('label', { for: 'signin-email' }, 'E-mail'), email),
    h('div', { class: 'field' }, h('label', { for: 'signin-password' }, 'Password'), password),
    msg, h('div', { class: 'row' }, submit));
  form.addEventListener('submit', async (e) => {
    e.preventDefault();
    clear(msg);
    submit.disabled = true;
    try {
      await api.login(email.value.trim(), password.value);
      password.value = '';
      onSignedIn();
      location.hash = nextAfterSignIn(query);
    } catch (err) {
      const b = errorOf(err);
      msg.append(h('p', { class: 'error-line', role: 'alert' }, b.code === 'unauthorized' ? 'Wrong e-mail or password.' : b.message));
    } finally { submit.disabled = false; }
  });
  root.append(h('h1', {}, 'Sign in'), form);
  email.focus();
}

/** "Signed in as … · API tokens · Sign out" in the header (accounts mode only). */
export async function renderUserBox(el: HTMLElement): Promise<void> {
  clear(el);
  try {
    const me = await api.me();
    if (!me.user) return;
    const out = h('button', { type: 'button', id: 'signout', class: 'secondary small', onclick: async () => {
      try { await api.logout(); } catch { /* the session may be gone already */ }
      clear(el);
      location.hash = '#/signin';
    } }, 'Sign out');
    const invites = h('a', { href: '#/auth/invitations', id: 'invitations-link' }, 'Invitations');
    el.append(h('span', { id: 'user-email' }, me.user.email), ' ', h('a', { href: '#/auth/tokens' }, 'API tokens'), ' ', invites, ' ', out);
    try {
      const n = (await api.myInvitations()).items.length;
      if (n) invites.textContent = `Invitations (${n})`;
    } catch { /* the count is a hint only */ }
  } catch { /* not signed in: the sign-in page shows */ }
}

export async function tokensView(root: HTMLElement): Promise<void> {
  const listHost = h('div', { id: 'tokens-table' }, 'Loading…');
  const secretHost = h('div', { id: 'token-secret', 'aria-live': 'polite' });
  const name = h('input', { type: 'text', id: 'token-name', placeholder: 'laptop', required: true, maxlength: 200 });
  const ro = h('input', { type: 'checkbox', id: 'token-readonly' });
  // the lifetime: none or 1-365 days (TOKEN_MAX_DAYS, docs/security.md)
  const expiry = h('select', { id: 'token-expiry' },
    ...([['', 'never'], ['7', '7 days'], ['30', '30 days'], ['90', '90 days'], ['365', '1 year']] as const)
      .map(([v, label]) => h('option', { value: v, selected: v === '90' }, label)));
  const form = h('form', { class: 'row', id: 'token-form' },
    h('label', { for: 'token-name' }, 'Name'), name,
    h('label', { class: 'check', for: 'token-readonly' }, ro, ' read-only (GET only)'),
    h('label', { for: 'token-expiry' }, 'Expires after'), expiry,
    h('button', { type: 'submit', id: 'token-create' }, 'Create token'));
  const load = async () => {
    try {
      const { items } = await api.tokens();
      clear(listHost);
      listHost.append(items.length ? tokensTable(items, load) : h('p', {}, 'No tokens yet.'));
    } catch (e) { clear(listHost); showError(listHost, e); }
  };
  form.addEventListener('submit', async (e) => {
    e.preventDefault();
    clear(secretHost);
    try {
      const t = await api.createToken(name.value.trim() || 'token', ro.checked, expiry.value ? Number(expiry.value) : null);
      name.value = '';
      const code = h('code', { id: 'token-value' }, t.token);
      secretHost.append(h('div', { class: 'card' },
        h('p', {}, h('strong', {}, `Token “${t.name}”${t.read_only ? ' (read-only)' : ''}: `), 'copy it now, it is shown only once.',
          ' ', t.expires_at ? `It expires on ${fmtDate(t.expires_at)}.` : 'It never expires.'),
        h('p', {}, code, ' ', h('button', { type: 'button', class: 'small', onclick: () => void navigator.clipboard?.writeText(t.token) }, 'Copy')),
        h('p', { class: 'muted' }, 'Use it as: Authorization: Bearer <token>')));
      await load();
    } catch (err) { showError(secretHost, err); }
  });
  root.append(h('h1', {}, 'API tokens'),
    section('New token', form, secretHost),
    section('Your tokens', listHost),
    section('Password', passwordForm()));
  await load();
}

/** Change your own password; the other browser sessions end, tokens stay. */
function passwordForm(): HTMLElement {
  const cur = h('input', { type: 'password', id: 'pw-current', autocomplete: 'current-password', required: true });
  const next = h('input', { type: 'password', id: 'pw-new', autocomplete: 'new-password', required: true, minlength: 10 });
  const again = h('input', { type: 'password', id: 'pw-again', autocomplete: 'new-password', required: true, minlength: 10 });
  const msg = h('div', { id: 'pw-message', 'aria-live': 'polite' });
  const form = h('form', { class: 'card', id: 'password-form' },
    h('div', { class: 'field' }, h('label', { for: 'pw-current' }, 'Current password'), cur),
    h('div', { class: 'field' }, h('label', { for: 'pw-new' }, 'New password (at least 10 characters)'), next),
    h('div', { class: 'field' }, h('label', { for: 'pw-again' }, 'New password again'), again),
    msg, h('div', { class: 'row' }, h('button', { type: 'submit', id: 'pw-submit' }, 'Change password')));
  form.addEventListener('submit', async (e) => {
    e.preventDefault();
    clear(msg);
    if (next.value !== again.value) {
      msg.append(h('p', { class: 'error-line', role: 'alert' }, 'The two new passwords differ.'));
      return;
    }
    try {
      const r = await api.changePassword(cur.value, next.value);
      cur.value = next.value = again.value = '';
      msg.append(h('p', { class: 'ok' }, `Password changed; ${r.sessions_ended} other browser session(s) signed out. API tokens stay valid.`));
    } catch (err) {
      msg.append(h('p', { class: 'error-line', role: 'alert' }, errorOf(err).message));
    }
  });
  return form;
}

function tokensTable(items: ApiToken[], reload: () => Promise<void>): HTMLElement {
  return h('table', { class: 'data' },
    h('thead', {}, h('tr', {}, ['Name', 'Access', 'Created', 'Last used', 'Expires', 'Revoked', ''].map((c) => h('th', { scope: 'col' }, c)))),
    h('tbody', {}, items.map((t) => h('tr', { 'data-id': t.id },
      h('td', {}, t.name), h('td', {}, t.read_only ? 'read-only' : 'read + write'),
      h('td', {}, fmtDate(t.created_at)), h('td', {}, fmtDate(t.last_used_at)),
      h('td', { class: 'token-expires' }, tokenExpiry(t)), h('td', {}, fmtDate(t.revoked_at)),
      h('td', {}, t.revoked_at ? null : h('button', { type: 'button', class: 'danger small', 'aria-label': `revoke token ${t.name}`,
        onclick: async () => { await api.revokeToken(t.id); await reload(); } }, 'Revoke'))))));
}

/** "never", the date, or "expired <date>". */
export function tokenExpiry(t: Pick<ApiToken, 'expires_at'>, now: number = Date.now()): string {
  if (!t.expires_at) return 'never';
  return Date.parse(t.expires_at) <= now ? `expired ${fmtDate(t.expires_at)}` : fmtDate(t.expires_at);
}

/** The invitations to teams sent to the signed-in user's e-mail: accept (become a member) or
 * decline. Membership exists only after acceptance (docs/security.md "Teams"). */
export async function invitationsView(root: HTMLElement, onChange: () => void = () => {}): Promise<void> {
  const host = h('div', { id: 'invitations' }, 'Loading…');
  const msg = h('div', { id: 'invitations-message', 'aria-live': 'polite' });
  const act = async (what: () => Promise<unknown>, done: string) => {
    clear(msg);
    try { await what(); msg.append(h('p', { class: 'ok' }, done)); await load(); onChange(); } catch (e) { showError(msg, e); }
  };
  const row = (x: MyInvitation) => h('tr', { 'data-id': x.id },
    h('td', {}, x.team_name), h('td', {}, x.invited_by), h('td', {}, fmtDate(x.expires_at)),
    h('td', {},
      h('button', { type: 'button', class: 'small invitation-accept', 'aria-label': `accept the invitation to ${x.team_name}`,
        onclick: () => void act(() => api.acceptInvitation(x.id), `You are now a member of “${x.team_name}”.`) }, 'Accept'), ' ',
      h('button', { type: 'button', class: 'secondary small invitation-decline', 'aria-label': `decline the invitation to ${x.team_name}`,
        onclick: () => void act(() => api.declineInvitation(x.id), `Invitation to “${x.team_name}” declined.`) }, 'Decline')));
  const load = async () => {
    try {
      const { items } = await api.myInvitations();
      clear(host);
      host.append(items.length
        ? h('table', { class: 'data' }, h('thead', {}, h('tr', {}, ['Team', 'Invited by', 'Lapses', ''].map((c) => h('th', { scope: 'col' }, c)))),
          h('tbody', {}, items.map(row)))
        : h('p', { class: 'muted' }, 'No pending invitations.'));
    } catch (e) { clear(host); showError(host, e); }
  };
  root.append(h('h1', {}, 'Team invitations'),
    section('Pending', h('p', { class: 'muted' }, 'A team owner invited your e-mail address. You join only when you accept.'), host, msg));
  await load();
}

/** #/reset?token=…: the one-time link an administrator issued; the user sets a new password
 * (no sign-in). The token leaves the address bar at once (history, screenshots). */
export function resetView(root: HTMLElement, query: URLSearchParams): void {
  const token = query.get('token') ?? '';
  if (token) history.replaceState(null, '', `${location.pathname}${location.search}#/reset`);
  const next = h('input', { type: 'password', id: 'reset-new', autocomplete: 'new-password', required: true, minlength: 10 });
  const again = h('input', { type: 'password', id: 'reset-again', autocomplete: 'new-password', required: true, minlength: 10 });
  const msg = h('div', { id: 'reset-message', 'aria-live': 'polite' });
  const submit = h('button', { type: 'submit', id: 'reset-submit' }, 'Set the new password');
  const form = h('form', { class: 'card signin', id: 'reset-form' },
    h('p', {}, 'Choose a new password: at least 10 characters and hard to guess (a few uncommon words work well). All your sessions end and your API tokens are revoked.'),
    h('div', { class: 'field' }, h('label', { for: 'reset-new' }, 'New password'), next),
    h('div', { class: 'field' }, h('label', { for: 'reset-again' }, 'New password again'), again),
    msg, h('div', { class: 'row' }, submit));
  form.addEventListener('submit', async (e) => {
    e.preventDefault();
    clear(msg);
    if (next.value !== again.value) {
      msg.append(h('p', { class: 'error-line', role: 'alert' }, 'The two passwords differ.'));
      return;
    }
    submit.disabled = true;
    try {
      const r = await api.completeReset(token, next.value);
      next.value = again.value = '';
      form.replaceChildren(h('p', { class: 'ok', id: 'reset-done' },
        `Password set; ${r.sessions_ended} session(s) signed out and ${r.tokens_revoked} API token(s) revoked. `,
        h('a', { href: '#/signin' }, 'Sign in')));
    } catch (err) {
      msg.append(h('p', { class: 'error-line', role: 'alert' }, errorOf(err).message));
    } finally { submit.disabled = false; }
  });
  root.append(h('h1', {}, 'Reset your password'), token
    ? form
    : h('p', { class: 'error-line', role: 'alert' }, 'This page needs the link an administrator gave you (#/reset?token=…).'));
}
