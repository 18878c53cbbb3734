/**
 * Accounts mode: share a recording, solution or comparison with a team (read or write) or by
 * an unlisted read-only link (docs/security.md). Shown to the owner only: the shares API
 * answers 403 to others and 409 in the single-user mode, and the section then stays empty.
 */
import { api } from '../api/client';
import type { ShareKind, ShareList, Team, TeamInvitation } from '../api/types';
import { clear, fmtDate, h } from '../ui/dom';
import { errorOf, section, showError } from './common';

/** The link a viewer opens: this page's address with the #/shared/<token> route. */
export function sharedLinkUrl(token: string, base: string = location.href): string {
  return `${base.split('#')[0]}#/shared/${encodeURIComponent(token)}`;
}

let accountsMode: Promise<boolean> | null = null;

/** Sharing exists only with accounts; the single-user mode shows no sharing UI at all. */
export function isAccountsMode(): Promise<boolean> {
  accountsMode ??= api.info().then((i) => i.mode === 'accounts').catch(() => false);
  return accountsMode;
}

export async function sharingSection(kind: ShareKind, id: string): Promise<HTMLElement | null> {
  if (!(await isAccountsMode())) return null;
  let shares: ShareList;
  try { shares = await api.shares(kind, id); } catch { return null; } // not the owner / local mode
  const teamsHost = h('div', { id: 'share-teams' });
  const linksHost = h('div', { id: 'share-links' });
  const secretHost = h('div', { id: 'share-link-new', 'aria-live': 'polite' });
  const msg = h('div', { id: 'share-message', 'aria-live': 'polite' });
  let teams: Team[] = [];

  const teamSel = h('select', { id: 'share-team' });
  const permSel = h('select', { id: 'share-permission' },
    h('option', { value: 'read' }, 'read'), h('option', { value: 'write' }, 'read + write'));
  const teamName = h('input', { type: 'text', id: 'team-name', placeholder: 'new team', maxlength: 200 });
  const memberEmail = h('input', { type: 'email', id: 'team-member', placeholder: 'e-mail to invite' });
  const invitesHost = h('div', { id: 'team-invitations' });
  let me: string | null = null;

  const say = (e: unknown) => { clear(msg); msg.append(h('p', { class: 'error-line', role: 'alert' }, errorOf(e).message)); };
  const render = async () => {
    try {
      [shares, teams] = await Promise.all([api.shares(kind, id), api.teams().then((r) => r.items)]);
    } catch (e) { clear(teamsHost); showError(teamsHost, e); return; }
    const name = (tid: string) => teams.find((t) => t.id === tid)?.name ?? tid;
    const chosen = teamSel.value;
    clear(teamSel);
    teamSel.append(...teams.map((t) => h('option', { value: t.id }, `${t.name} (${t.members.length})`)));
    if (teams.some((t) => t.id === chosen)) teamSel.value = chosen;
    await renderInvitations();
    clear(teamsHost);
    teamsHost.append(shares.teams.length
      ? h('table', { class: 'data' }, h('thead', {}, h('tr', {}, ['Team', 'Access', 'Since', ''].map((c) => h('th', { scope: 'col' }, c)))),
        h('tbody', {}, shares.teams.map((x) => h('tr', { 'data-id': x.id },
          h('td', {}, name(x.team_id)), h('td', {}, x.permission), h('td', {}, fmtDate(x.created_at)),
          h('td', {}, h('button', { type: 'button', class: 'danger small', 'aria-label': `stop sharing with ${name(x.team_id)}`,
            onclick: async () => { try { await api.unshare(kind, id, x.id); await render(); } catch (e) { say(e); } } }, 'Remove'))))))
      : h('p', { class: 'muted' }, 'Not shared with a team.'));
    clear(linksHost);
    const live = shares.links.filter((l) => !l.revoked_at);
    linksHost.append(live.length
      ? h('table', { class: 'data' }, h('thead', {}, h('tr', {}, ['Link', 'Created', ''].map((c) => h('th', { scope: 'col' }, c)))),
        h('tbody', {}, live.map((l) => h('tr', { 'data-id': l.id },
          h('td', {}, `read-only link ${l.id.slice(0, 8)}`), h('td', {}, fmtDate(l.created_at)),
          h('td', {}, h('button', { type: 'button', class: 'danger small', 'aria-label': `revoke link ${l.id.slice(0, 8)}`,
            onclick: async () => { try { await api.revokeLink(kind, id, l.id); clear(secretHost); await render(); } catch (e) { say(e); } } }, 'Revoke'))))))
      : h('p', { class: 'muted' }, 'No links.'));
  };

  // the chosen team's pending invitations (its owner only: others get 403 and see nothing)
  const renderInvitations = async () => {
    clear(invitesHost);
    const team = teams.find((t) => t.id === teamSel.value);
    if (!team) return;
    me ??= await api.me().then((m) => m.user?.id ?? null).catch(() => null);
    if (team.owner_id !== me) return;
    let items: TeamInvitation[];
    try { items = (await api.teamInvitations(team.id)).items; } catch { return; }
    invitesHost.append(items.length
      ? h('table', { class: 'data' }, h('caption', {}, `Invited to “${team.name}”, not yet accepted`),
        h('thead', {}, h('tr', {}, ['E-mail', 'Lapses', ''].map((c) => h('th', { scope: 'col' }, c)))),
        h('tbody', {}, items.map((x) => h('tr', { 'data-id': x.id },
          h('td', {}, x.email), h('td', {}, fmtDate(x.expires_at)),
          h('td', {}, h('button', { type: 'button', class: 'danger small', 'aria-label': `cancel the invitation of ${x.email}`,
            onclick: async () => { try { await api.cancelInvitation(team.id, x.id); await renderInvitations(); } catch (e) { say(e); } } }, 'Cancel'))))))
      : h('p', { class: 'muted' }, `No pending invitations to “${team.name}”.`));
  };
  teamSel.addEventListener('change', () => void renderInvitations());

  const shareForm = h('form', { class: 'row', id: 'share-form' },
    h('label', { for: 'share-team' }, 'Team'), teamSel, h('label', { for: 'share-permission' }, 'Access'), permSel,
    h('button', { type: 'submit', id: 'share-submit' }, 'Share'));
  shareForm.addEventListener('submit', async (e) => {
    e.preventDefault();
    clear(msg);
    if (!teamSel.value) { say(new Error('create a team first')); return; }
    try { await api.shareWithTeam(kind, id, teamSel.value, permSel.value === 'write' ? 'write' : 'read'); await render(); } catch (err) { say(err); }
  });
  const teamForm = h('form', { class: 'row', id: 'team-form' },
    teamName, h('button', { type: 'submit', class: 'secondary', id: 'team-create' }, 'Create team'),
    memberEmail, h('button', { type: 'button', class: 'secondary', id: 'team-invite', onclick: async () => {
      clear(msg);
      if (!teamSel.value || !memberEmail.value.trim()) { say(new Error('choose a team and give an e-mail')); return; }
      try {
        const inv = await api.invite(teamSel.value, memberEmail.value.trim());
        memberEmail.value = '';
        msg.append(h('p', { class: 'ok' }, `Invitation sent to ${inv.email}: they join when they accept it (under “Invitations” once signed in).`));
        await renderInvitations();
      } catch (err) { say(err); }
    } }, 'Invite to the chosen team'));
  teamForm.addEventListener('submit', async (e) => {
    e.preventDefault();
    clear(msg);
    if (!teamName.value.trim()) return;
    try { const t = await api.createTeam(teamName.value.trim()); teamName.value = ''; await render(); teamSel.value = t.id; } catch (err) { say(err); }
  });
  const linkBtn = h('button', { type: 'button', id: 'share-link-create', onclick: async () => {
    clear(secretHost);
    try {
      const l = await api.createLink(kind, id);
      const url = sharedLinkUrl(l.token);
      secretHost.append(h('div', { class: 'card' },
        h('p', {}, h('strong', {}, 'Read-only link: '), 'copy it now, it is shown only once.'),
        h('p', {}, h('code', { id: 'share-link-url' }, url), ' ',
          h('button', { type: 'button', class: 'small', onclick: () => void navigator.clipboard?.writeText(url) }, 'Copy'))));
      await render();
    } catch (err) { say(err); }
  } }, 'Create a read-only link');

  await render();
  return section('Sharing',
    h('h3', {}, 'Teams'), teamsHost, shareForm, teamForm, invitesHost,
    h('h3', {}, 'Links'), linksHost, h('div', { class: 'row' }, linkBtn), secretHost, msg);
}
