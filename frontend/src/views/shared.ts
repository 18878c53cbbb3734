/** #/shared/<token>: a recording, solution or comparison opened through an unlisted read-only link. */
import { api, authState } from '../api/client';
import { h } from '../ui/dom';
import { showError } from './common';
import { compareView } from './compare';
import { recordingView } from './recording';
import { solutionView } from './solution';

export async function sharedView(root: HTMLElement, token: string, sub: string | undefined, signal: AbortSignal): Promise<void> {
  authState.shareToken = token;
  const base = `#/shared/${token}`;
  let obj;
  try { obj = await api.shared(token); } catch (e) {
    root.append(h('h1', {}, 'Shared link'));
    showError(root, e);
    root.append(h('p', {}, 'The link may have been revoked.'));
    return;
  }
  root.append(h('p', { class: 'banner', id: 'shared-banner' }, 'Read-only view through a shared link.'));
  if (sub) {
    await solutionView(root, sub, signal, { readOnly: true, recordingHref: () => base });
  } else if (obj.object_type === 'recording' && obj.recording) {
    await recordingView(root, obj.recording.id, signal, { readOnly: true, solutionHref: (id) => `${base}/solutions/${id}` }, obj.recording);
  } else if (obj.object_type === 'solution' && obj.solution) {
    await solutionView(root, obj.solution.id, signal, { readOnly: true, recordingHref: () => base });
  } else if (obj.object_type === 'comparison' && obj.comparison) {
    const ids = obj.comparison.solutions.map((s) => s.id);
    await compareView(root, new URLSearchParams({ ids: ids.join(','), baseline: obj.comparison.baseline_id }), signal);
  } else root.append(h('p', {}, `Unknown shared object ${obj.object_type}.`));
}
