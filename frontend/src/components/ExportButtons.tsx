import { useEffect, useRef, useState } from 'react';

import { DownloadError, downloadFile, formatBytes, type DownloadProgress } from './download';
import './ExportButtons.css';

export type ExportScope = { kind: 'subject'; id: number; code: string } | { kind: 'session'; id: string };

type Format = 'csv' | 'parquet' | 'mat' | 'zip';

const BUTTONS: { format: Format; label: string; title: string }[] = [
  { format: 'csv', label: 'Metrics CSV', title: 'One row per task with its scores; opens in a spreadsheet' },
  { format: 'parquet', label: 'Metrics Parquet', title: 'The same table as Parquet (pandas, R arrow)' },
  { format: 'mat', label: 'Metrics .mat', title: 'The same table as a MATLAB file (one column vector per column)' },
  {
    format: 'zip',
    label: 'All data (ZIP, with data dictionary)',
    title: 'Every task’s 1 kHz samples, the metrics table, the protocol and the data dictionary',
  },
];

function base(scope: ExportScope): string {
  return scope.kind === 'subject'
    ? `/api/v1/subjects/${scope.id}`
    : `/api/v1/sessions/${encodeURIComponent(scope.id)}`;
}

/** API path of one export of the scope (see docs/data-dictionary.md). */
export function exportUrl(scope: ExportScope, format: Format): string {
  return format === 'zip' ? `${base(scope)}/export.zip` : `${base(scope)}/metrics.${format}`;
}

function fallbackName(scope: ExportScope, format: Format): string {
  const stem = scope.kind === 'subject' ? `subject-${scope.code}` : `session-${scope.id}`;
  return format === 'zip' ? `${stem}.zip` : `${stem}-metrics.${format}`;
}

function progressText(p: DownloadProgress): string {
  if (p.total) return `${formatBytes(p.received)} of ${formatBytes(p.total)} (${Math.floor((100 * p.received) / p.total)} %)`;
  return `${formatBytes(p.received)} received`;
}

/**
 * Download buttons for a subject's or a session's data: the per-task metrics
 * table as CSV, Parquet or .mat, and the ZIP with every sample file and the
 * data dictionary (with its progress, since it can take a while).
 */
export function ExportButtons({ scope }: { scope: ExportScope }) {
  const [busy, setBusy] = useState<Format | null>(null);
  const [progress, setProgress] = useState<DownloadProgress | null>(null);
  const [message, setMessage] = useState<{ kind: 'done' | 'error'; text: string } | null>(null);
  const abort = useRef<AbortController | null>(null);
  useEffect(() => () => abort.current?.abort(), []);

  async function start(format: Format, label: string) {
    abort.current?.abort();
    const controller = new AbortController();
    abort.current = controller;
    setBusy(format);
    setMessage(null);
    setProgress(format === 'zip' ? { received: 0, total: null } : null);
    try {
      const result = await downloadFile(exportUrl(scope, format), {
        fallbackName: fallbackName(scope, format),
        signal: controller.signal,
        onProgress: format === 'zip' ? (p) => setProgress(p) : undefined,
      });
      if (controller.signal.aborted) return;
      setMessage({ kind: 'done', text: `${label}: saved ${result.filename} (${formatBytes(result.size)}).` });
    } catch (thrown) {
      if (controller.signal.aborted) return;
      setMessage({
        kind: 'error',
        text: thrown instanceof DownloadError ? thrown.message : 'The export could not be made: something went wrong in the browser. Try again.',
      });
    } finally {
      if (abort.current === controller) {
        abort.current = null;
        setBusy(null);
        setProgress(null);
      }
    }
  }

  const what = scope.kind === 'subject' ? `all sessions of ${scope.code}` : 'this session';
  return (
    <div className="export-buttons" data-testid="export-buttons" role="group" aria-label={`Download ${what}`}>
      <div className="export-buttons__row">
        {BUTTONS.map(({ format, label, title }) => (
          <button
            key={format}
            type="button"
            className="button"
            data-testid={`export-${format}`}
            title={title}
            disabled={busy !== null}
            aria-busy={busy === format ? true : undefined}
            onClick={() => void start(format, label)}
          >
            {busy === format ? `${label} — preparing…` : label}
          </button>
        ))}
      </div>
      {progress ? (
        <div className="export-buttons__progress">
          <progress
            data-testid="export-progress"
            aria-label="ZIP download"
            max={progress.total ?? undefined}
            value={progress.total ? progress.received : undefined}
            aria-valuetext={progressText(progress)}
          />
          <span>{progressText(progress)}</span>
        </div>
      ) : null}
      <p className="export-buttons__status" aria-live="polite" data-testid="export-status">
        {progress ? `Downloading the ZIP: ${progressText(progress)}` : message?.kind === 'done' ? message.text : ''}
      </p>
      {message?.kind === 'error' ? (
        <p className="alert alert--error" role="alert" data-testid="export-error">
          {message.text}
        </p>
      ) : null}
    </div>
  );
}
