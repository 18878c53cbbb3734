/** Accounts mode: sign-in page, sign-out, API tokens (docs/api.md "Authentication"). */
import { api } from '../api/client';
import type { ApiToken } from '../api/types';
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
    el.append(h('span', { id: 'user-email' }, me.user.email), ' ', h('a', { href: '#/auth/tokens' }, 'API tokens'), ' ', out);
  } catch { /* not signed in: the sign-in page shows */ }
}

export async function tokensView(root: HTMLElement): Promise<void> {
  const listHost = h('div', { id: 'tokens-table' }, 'Loading…');
  const secretHost = h('div', { id: 'token-secret', 'aria-live': 'polite' });
  const name = h('input', { type: 'text', id: 'token-name', placeholder: 'laptop', required: true, maxlength: 200 });
  const ro = h('input', { type: 'checkbox', id: 'token-readonly' });
  const form = h('form', { class: 'row', id: 'token-form' },
    h('label', { for: 'token-name' }, 'Name'), name,
    h('label', { class: 'check', for: 'token-readonly' }, ro, ' read-only (GET only)'),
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
      const t = await api.createToken(name.value.trim() || 'token', ro.checked);
      name.value = '';
      const code = h('code', { id: 'token-value' }, t.token);
      secretHost.append(h('div', { class: 'card' },
        h('p', {}, h('strong', {}, `Token “${t.name}”${t.read_only ? ' (read-only)' : ''}: `), 'copy it now, it is shown only once.'),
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
    h('thead', {}, h('tr', {}, ['Name', 'Access', 'Created', 'Last used', 'Revoked', ''].map((c) => h('th', { scope: 'col' }, c)))),
    h('tbody', {}, items.map((t) => h('tr', { 'data-id': t.id },
      h('td', {}, t.name), h('td', {}, t.read_only ? 'read-only' : 'read + write'),
      h('td', {}, fmtDate(t.created_at)), h('td', {}, fmtDate(t.last_used_at)), h('td', {}, fmtDate(t.revoked_at)),
      h('td', {}, t.revoked_at ? null : h('button', { type: 'button', class: 'danger small', 'aria-label': `revoke token ${t.name}`,
        onclick: async () => { await api.revokeToken(t.id); await reload(); } }, 'Revoke'))))));
}
