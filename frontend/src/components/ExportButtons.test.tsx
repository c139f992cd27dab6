import { act, fireEvent, render, screen, waitFor } from '@testing-library/react';
import { afterEach, beforeEach, describe, expect, it, vi } from 'vitest';

import { ExportButtons, exportUrl } from './ExportButtons';
import { filenameFromDisposition } from './download';

/** A body the test feeds chunk by chunk, so progress can be watched between chunks. */
function controlledStream() {
  let controller!: ReadableStreamDefaultController<Uint8Array>;
  const stream = new ReadableStream<Uint8Array>({
    start(c) {
      controller = c;
    },
  });
  return { stream, push: (n: number) => controller.enqueue(new Uint8Array(n).fill(7)), close: () => controller.close() };
}

let saved: { name: string; blob: Blob }[];
let clicks: ReturnType<typeof vi.fn>;

beforeEach(() => {
  saved = [];
  let lastBlob: Blob | null = null;
  vi.spyOn(URL, 'createObjectURL').mockImplementation((b: Blob | MediaSource) => {
    lastBlob = b as Blob;
    return 'blob:duet/1';
  });
  vi.spyOn(URL, 'revokeObjectURL').mockImplementation(() => {});
  clicks = vi.fn(function (this: HTMLAnchorElement) {
    if (lastBlob) saved.push({ name: this.download, blob: lastBlob });
  });
  vi.spyOn(HTMLAnchorElement.prototype, 'click').mockImplementation(clicks as unknown as () => void);
});

afterEach(() => {
  vi.useRealTimers();
});

describe('ExportButtons', () => {
  it('points every button of a session and of a subject at its API path', () => {
    const session = { kind: 'session', id: 'abc-123' } as const;
    const subject = { kind: 'subject', id: 7, code: 'S-7' } as const;
    expect(exportUrl(session, 'csv')).toBe('/api/v1/sessions/abc-123/metrics.csv');
    expect(exportUrl(session, 'parquet')).toBe('/api/v1/sessions/abc-123/metrics.parquet');
    expect(exportUrl(session, 'mat')).toBe('/api/v1/sessions/abc-123/metrics.mat');
    expect(exportUrl(session, 'zip')).toBe('/api/v1/sessions/abc-123/export.zip');
    expect(exportUrl(subject, 'mat')).toBe('/api/v1/subjects/7/metrics.mat');
    expect(exportUrl(subject, 'zip')).toBe('/api/v1/subjects/7/export.zip');
    render(<ExportButtons scope={subject} />);
    expect(screen.getByTestId('export-csv').textContent).toBe('Metrics CSV');
    expect(screen.getByTestId('export-parquet').textContent).toBe('Metrics Parquet');
    expect(screen.getByTestId('export-mat').textContent).toBe('Metrics .mat');
    expect(screen.getByTestId('export-zip').textContent).toBe('All data (ZIP, with data dictionary)');
  });

  it('streams the ZIP with the cookie, shows bytes and percent, and saves it under the server’s name', async () => {
    const body = controlledStream();
    const fetchMock = vi.fn(
      async () =>
        new Response(body.stream, {
          status: 200,
          headers: {
            'Content-Type': 'application/zip',
            'Content-Length': '2048',
            'Content-Disposition': 'attachment; filename="session-abc.zip"',
          },
        }),
    );
    vi.stubGlobal('fetch', fetchMock);
    render(<ExportButtons scope={{ kind: 'session', id: 'abc' }} />);
    fireEvent.click(screen.getByTestId('export-zip'));

    const bar = await screen.findByRole('progressbar');
    expect(fetchMock).toHaveBeenCalledWith('/api/v1/sessions/abc/export.zip', expect.objectContaining({ credentials: 'include' }));
    expect((screen.getByTestId('export-csv') as HTMLButtonElement).disabled).toBe(true);

    await act(async () => body.push(512));
    await waitFor(() => expect(bar.getAttribute('aria-valuetext')).toBe('512 B of 2 kB (25 %)'));
    expect(screen.getByTestId('export-status').textContent).toContain('25 %');
    expect(saved).toHaveLength(0); // nothing saved before the body has ended

    await act(async () => {
      body.push(1536);
      body.close();
    });
    await waitFor(() => expect(saved).toHaveLength(1));
    expect(saved[0]!.name).toBe('session-abc.zip');
    expect(saved[0]!.blob.size).toBe(2048);
    expect(saved[0]!.blob.type).toBe('application/zip');
    await waitFor(() => expect(screen.queryByRole('progressbar')).toBeNull());
    expect(screen.getByTestId('export-status').textContent).toBe(
      'All data (ZIP, with data dictionary): saved session-abc.zip (2 kB).',
    );
    expect((screen.getByTestId('export-csv') as HTMLButtonElement).disabled).toBe(false);
  });

  it('shows bytes received without a percentage when the length is unknown', async () => {
    const body = controlledStream();
    vi.stubGlobal('fetch', vi.fn(async () => new Response(body.stream, { status: 200, headers: { 'Content-Type': 'application/zip' } })));
    render(<ExportButtons scope={{ kind: 'subject', id: 3, code: 'S-3' }} />);
    fireEvent.click(screen.getByTestId('export-zip'));
    const bar = await screen.findByRole('progressbar');
    await act(async () => body.push(3 * 1024 * 1024));
    await waitFor(() => expect(bar.getAttribute('aria-valuetext')).toBe('3.0 MB received'));
    expect(bar.hasAttribute('value')).toBe(false); // indeterminate
    await act(async () => body.close());
    await waitFor(() => expect(saved).toHaveLength(1));
    expect(saved[0]!.name).toBe('subject-S-3.zip'); // no Content-Disposition: the fallback name
  });

  it('saves a metrics table without a progress bar', async () => {
    vi.stubGlobal(
      'fetch',
      vi.fn(
        async () =>
          new Response('task_id,score\nx,71.5\n', {
            status: 200,
            headers: { 'Content-Type': 'text/csv', 'Content-Disposition': 'attachment; filename="subject-S-3-metrics.csv"' },
          }),
      ),
    );
    render(<ExportButtons scope={{ kind: 'subject', id: 3, code: 'S-3' }} />);
    fireEvent.click(screen.getByTestId('export-csv'));
    await waitFor(() => expect(saved).toHaveLength(1));
    expect(screen.queryByRole('progressbar')).toBeNull();
    expect(saved[0]!.name).toBe('subject-S-3-metrics.csv');
    expect(await saved[0]!.blob.text()).toBe('task_id,score\nx,71.5\n');
  });

  it('says in plain words why an export failed, without saving anything', async () => {
    vi.stubGlobal(
      'fetch',
      vi.fn(
        async () =>
          new Response(JSON.stringify({ error: { status: 404, code: 'not_found', message: 'Session abc not found' } }), {
            status: 404,
            headers: { 'Content-Type': 'application/json' },
          }),
      ),
    );
    render(<ExportButtons scope={{ kind: 'session', id: 'abc' }} />);
    fireEvent.click(screen.getByTestId('export-parquet'));
    expect((await screen.findByRole('alert')).textContent).toBe('The export could not be made: Session abc not found.');
    expect(saved).toHaveLength(0);

    vi.stubGlobal('fetch', vi.fn(async () => new Response('oops', { status: 500 })));
    fireEvent.click(screen.getByTestId('export-mat'));
    await waitFor(() =>
      expect(screen.getByRole('alert').textContent).toBe('The export could not be made: the server had a problem. Try again in a minute.'),
    );

    vi.stubGlobal('fetch', vi.fn(async () => Promise.reject(new TypeError('Failed to fetch'))));
    fireEvent.click(screen.getByTestId('export-zip'));
    await waitFor(() => expect(screen.getByRole('alert').textContent).toContain('the server could not be reached'));
    expect(saved).toHaveLength(0);
  });

  it('reads the filename from Content-Disposition and never a path', () => {
    expect(filenameFromDisposition('attachment; filename="task-1.csv"')).toBe('task-1.csv');
    expect(filenameFromDisposition("attachment; filename*=UTF-8''S%C3%B8-1.zip")).toBe('Sø-1.zip');
    expect(filenameFromDisposition('attachment; filename="../../etc/passwd"')).toBe('passwd');
    expect(filenameFromDisposition(null)).toBeNull();
  });
});
