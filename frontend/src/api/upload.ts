/** Upload a field run as one multipart request with XMLHttpRequest (for upload progress). */
import { perFileProgress } from '../lib/upload_progress';
import { API, ApiError, credentialHeaders, handleUnauthorized, parseErrorBody } from './client';
import type { Recording } from './types';

export interface UploadRequest {
  files: File[];
  runJson?: string;
  name?: string;
  tags?: string;
}

export interface UploadHandle {
  promise: Promise<{ status: number; recording: Recording }>;
  abort: () => void;
}

export function uploadRecording(req: UploadRequest, onProgress: (perFile: number[], overall: number) => void): UploadHandle {
  const xhr = new XMLHttpRequest();
  const form = new FormData();
  for (const f of req.files) form.append('files', f, f.name);
  if (req.runJson) form.append('run_json', req.runJson);
  if (req.name) form.append('name', req.name);
  if (req.tags) form.append('tags', req.tags);
  const sizes = req.files.map((f) => f.size);
  const promise = new Promise<{ status: number; recording: Recording }>((resolve, reject) => {
    xhr.upload.onprogress = (e) => {
      if (e.lengthComputable) onProgress(perFileProgress(sizes, e.loaded, e.total), e.loaded / e.total);
    };
    xhr.onload = () => {
      if (xhr.status >= 200 && xhr.status < 300) {
        onProgress(sizes.map(() => 1), 1);
        resolve({ status: xhr.status, recording: JSON.parse(xhr.responseText) as Recording });
      } else {
        handleUnauthorized(xhr.status, '/recordings');
        reject(new ApiError(xhr.status, parseErrorBody(xhr.status, xhr.responseText)));
      }
    };
    xhr.onerror = () => reject(new ApiError(0, { code: 'network', message: 'network error during upload', details: [] }));
    xhr.onabort = () => reject(new ApiError(0, { code: 'aborted', message: 'upload cancelled', details: [] }));
  });
  xhr.open('POST', `${API}/recordings`);
  xhr.setRequestHeader('Accept', 'application/json');
  for (const [k, v] of Object.entries(credentialHeaders('POST'))) xhr.setRequestHeader(k, v);
  xhr.send(form);
  return { promise, abort: () => xhr.abort() };
}
