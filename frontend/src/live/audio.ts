/**
 * Beeps at task start and end (Web Audio). Browsers only let a page make
 * sound after a user gesture, so the AudioContext is created/resumed on the
 * first pointer or key press (`unlockOnFirstGesture`).
 */
export type BeepKind = 'start' | 'end' | 'other';

export class Beeper {
  private ctx: AudioContext | null = null;
  /** Beeps requested (played or not: a locked context cannot sound). */
  played = 0;
  muted = false;

  get unlocked(): boolean {
    return this.ctx !== null && this.ctx.state === 'running';
  }

  /** Create/resume the context; call from a user gesture. */
  unlock(): void {
    try {
      if (!this.ctx) {
        const Ctor: typeof AudioContext | undefined =
          window.AudioContext ?? (window as unknown as { webkitAudioContext?: typeof AudioContext }).webkitAudioContext;
        if (!Ctor) return;
        this.ctx = new Ctor();
      }
      if (this.ctx.state === 'suspended') void this.ctx.resume();
    } catch {
      this.ctx = null;
    }
  }

  /** Listen for the first gesture; returns a function removing the listeners. */
  unlockOnFirstGesture(target: EventTarget = window): () => void {
    const handler = () => {
      this.unlock();
      if (this.unlocked) remove();
    };
    const remove = () => {
      target.removeEventListener('pointerdown', handler, true);
      target.removeEventListener('keydown', handler, true);
    };
    target.addEventListener('pointerdown', handler, true);
    target.addEventListener('keydown', handler, true);
    return remove;
  }

  beep(kind: BeepKind): void {
    this.played++;
    const ctx = this.ctx;
    if (!ctx || this.muted || ctx.state !== 'running') return;
    // Start: one higher tone; end: a lower, longer one (distinguishable without looking).
    const freq = kind === 'start' ? 880 : kind === 'end' ? 587 : 740;
    const dur = kind === 'end' ? 0.35 : 0.2;
    const t = ctx.currentTime;
    const osc = ctx.createOscillator();
    const gain = ctx.createGain();
    osc.type = 'sine';
    osc.frequency.value = freq;
    gain.gain.setValueAtTime(0.0001, t);
    gain.gain.exponentialRampToValueAtTime(0.3, t + 0.01);
    gain.gain.exponentialRampToValueAtTime(0.0001, t + dur);
    osc.connect(gain).connect(ctx.destination);
    osc.start(t);
    osc.stop(t + dur + 0.02);
  }

  close(): void {
    void this.ctx?.close();
    this.ctx = null;
  }
}
