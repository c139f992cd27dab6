import { useEffect, useLayoutEffect, useRef } from 'react';

import type { LiveClient } from '../live/client';
import { LiveRenderer } from '../live/renderer';

interface Props {
  client: LiveClient;
  /** Terminal the inside/outside cue follows (the active limb). */
  cueTerminal: 1 | 2;
  lookAheadS?: number;
  historyS?: number;
  className?: string;
  /** Called once with the renderer (pointer input needs its axis). */
  onRenderer?: (renderer: LiveRenderer | null) => void;
  label?: string;
}

/**
 * Mounts the canvas and hands it to a {@link LiveRenderer}; React renders this
 * once, the renderer draws every animation frame on its own.
 */
export function LiveCanvas({ client, cueTerminal, lookAheadS = 1, historyS = 8, className, onRenderer, label }: Props) {
  const canvasRef = useRef<HTMLCanvasElement>(null);
  // The renderer reads the newest cue each frame; the ref is updated after each commit
  // (not during render, which React may repeat or discard).
  const cueRef = useRef(cueTerminal);
  useLayoutEffect(() => {
    cueRef.current = cueTerminal;
  }, [cueTerminal]);

  useEffect(() => {
    const canvas = canvasRef.current;
    if (!canvas) return;
    let renderer: LiveRenderer;
    try {
      renderer = new LiveRenderer(canvas, client, { lookAheadS, historyS, cueTerminal: () => cueRef.current });
    } catch {
      return; // no 2D context (test DOM)
    }
    renderer.start();
    onRenderer?.(renderer);
    const off = client.onEvent((e) => {
      if (e.event === 'task_start') renderer.resetRange();
    });
    return () => {
      off();
      renderer.stop();
      onRenderer?.(null);
    };
  }, [client, lookAheadS, historyS, onRenderer]);

  return (
    <canvas
      ref={canvasRef}
      className={className ?? 'live-canvas'}
      data-testid="live-canvas"
      role="img"
      aria-label={
        label ??
        'Live view: the blue band is the target; the orange line is your left handle, the green dashed line your right handle.'
      }
    />
  );
}
