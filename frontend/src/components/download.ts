/**
 * File downloads from the API with the session cookie (same origin,
 * `credentials: 'include'`, as ../api/client-config.ts sets for the generated
 * client), streamed so a long ZIP can show how far it has got, then saved
 * through a Blob object URL and an <a download> named as the server names it.
 */
import { toApiError } from '../api/errors';

export interface DownloadProgress {
  /** Bytes received so far. */
  received: number;
  /** Content-Length when the server sent one (streamed ZIPs do not). */
  total: number | null;
}

export interface DownloadResult {
  filename: string;
  size: number;
}

/** Why a download failed, in words a therapist can act on. */
export class DownloadError extends Error {
  readonly status: number;
  constructor(message: string, status: number) {
    super(message);
    this.name = 'DownloadError';
    this.status = status;
  }
}

/** The filename in a Content-Disposition header (RFC 6266: filename*= first), or null. */
export function filenameFromDisposition(header: string | null): string | null {
  if (!header) return null;
  const star = /filename\*\s*=\s*(?:UTF-8|utf-8)''([^;]+)/.exec(header);
  if (star) {
    try {
      return decodeURIComponent((star[1] ?? '').trim());
    } catch {
      /* fall through to the plain form */
    }
  }
  const plain = /filename\s*=\s*"([^"]*)"|filename\s*=\s*([^;]+)/.exec(header);
  const name = plain ? (plain[1] ?? plain[2] ?? '').trim() : '';
  // Never let a header pick a directory: keep only the last path segment.
  const base = name.split(/[\\/]/).pop() ?? '';
  return base === '' ? null : base;
}

function plainReason(status: number, serverMessage: string | null): string {
  if (status === 0) return 'the server could not be reached. Check the connection and try again.';
  if (status === 401) return 'your sign-in has expired. Sign in again and retry.';
  if (status === 403) return 'your account may not download this data.';
  if (status === 404) return serverMessage ? `${serverMessage.replace(/\.$/, '')}.` : 'it was not found.';
  if (status >= 500) return 'the server had a problem. Try again in a minute.';
  return serverMessage ? `${serverMessage.replace(/\.$/, '')}.` : `the server answered ${status}.`;
}

async function failure(response: Response): Promise<DownloadError> {
  let body: unknown = null;
  try {
    body = await response.json();
  } catch {
    body = null;
  }
  const message = body === null ? null : toApiError(body, response.status).message;
  return new DownloadError(`The export could not be made: ${plainReason(response.status, message)}`, response.status);
}

/** Hand the bytes to the browser as a file (object URL + a temporary <a download>). */
export function saveBlob(blob: Blob, filename: string): void {
  const url = URL.createObjectURL(blob);
  const a = document.createElement('a');
  a.href = url;
  a.download = filename;
  a.rel = 'noopener';
  a.style.display = 'none';
  document.body.appendChild(a);
  try {
    a.click();
  } finally {
    a.remove();
    // Give the browser a moment to start the save before the URL goes.
    setTimeout(() => URL.revokeObjectURL(url), 60_000);
  }
}

/**
 * Fetch ``url`` (an API path such as "/api/v1/sessions/…/export.zip") and save it.
 * Throws DownloadError with a plain sentence when it cannot.
 */
export async function downloadFile(
  url: string,
  {
    fallbackName,
    onProgress,
    signal,
  }: { fallbackName: string; onProgress?: (p: DownloadProgress) => void; signal?: AbortSignal },
): Promise<DownloadResult> {
  let response: Response;
  try {
    response = await fetch(url, { credentials: 'include', signal });
  } catch (thrown) {
    if (signal?.aborted) throw thrown;
    throw new DownloadError(`The export could not be made: ${plainReason(0, null)}`, 0);
  }
  if (!response.ok) throw await failure(response);
  const lengthHeader = response.headers.get('Content-Length');
  const parsed = lengthHeader === null ? NaN : Number(lengthHeader);
  const total = Number.isFinite(parsed) && parsed > 0 ? parsed : null;
  const type = response.headers.get('Content-Type') ?? 'application/octet-stream';
  const filename = filenameFromDisposition(response.headers.get('Content-Disposition')) ?? fallbackName;
  const chunks: Uint8Array[] = [];
  let received = 0;
  onProgress?.({ received, total });
  try {
    if (response.body) {
      const reader = response.body.getReader();
      for (;;) {
        const { done, value } = await reader.read();
        if (done) break;
        if (value) {
          chunks.push(value);
          received += value.byteLength;
          onProgress?.({ received, total });
        }
      }
    } else {
      const whole = new Uint8Array(await response.arrayBuffer());
      chunks.push(whole);
      received = whole.byteLength;
      onProgress?.({ received, total });
    }
  } catch (thrown) {
    if (signal?.aborted) throw thrown;
    throw new DownloadError('The export could not be made: the connection broke off during the download. Try again.', 0);
  }
  saveBlob(new Blob(chunks as BlobPart[], { type }), filename);
  return { filename, size: received };
}

/** "3.4 MB" */
export function formatBytes(n: number): string {
  if (n < 1024) return `${n} B`;
  if (n < 1024 * 1024) return `${(n / 1024).toFixed(0)} kB`;
  return `${(n / (1024 * 1024)).toFixed(1)} MB`;
}
