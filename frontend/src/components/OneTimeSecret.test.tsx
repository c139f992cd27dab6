import { fireEvent, render, screen, waitFor } from '@testing-library/react';
import { describe, expect, it, vi } from 'vitest';

import { OneTimeSecret } from './OneTimeSecret';

function show(onDone = vi.fn()) {
  render(
    <OneTimeSecret
      secret="rig_s3cret"
      title={<>New token for <strong>ward-3</strong>:</>}
      hint="Put it in DUET_RIG_TOKEN."
      onDone={onDone}
      testId="box"
      partsTestId="secret"
    />,
  );
  return onDone;
}

describe('OneTimeSecret', () => {
  it('shows the secret once, says so, and copies it', async () => {
    const writeText = vi.fn(async () => {});
    Object.defineProperty(navigator, 'clipboard', { value: { writeText }, configurable: true });
    show();
    expect(screen.getByTestId('box').getAttribute('role')).toBe('status');
    expect(screen.getByTestId('secret-value').textContent).toBe('rig_s3cret');
    expect(screen.getByTestId('box').textContent).toContain('It will not be shown again. Put it in DUET_RIG_TOKEN.');
    fireEvent.click(screen.getByTestId('secret-copy'));
    await waitFor(() => expect(screen.getByTestId('secret-copy').textContent).toBe('Copied'));
    expect(writeText).toHaveBeenCalledWith('rig_s3cret');
  });

  it('says nothing was copied when the clipboard refuses', async () => {
    const writeText = vi.fn(async () => {
      throw new Error('denied');
    });
    Object.defineProperty(navigator, 'clipboard', { value: { writeText }, configurable: true });
    show();
    fireEvent.click(screen.getByTestId('secret-copy'));
    await waitFor(() => expect(writeText).toHaveBeenCalled());
    expect(screen.getByTestId('secret-copy').textContent).toBe('Copy');
  });

  it('Done hands it back', () => {
    const onDone = show();
    fireEvent.click(screen.getByTestId('secret-done'));
    expect(onDone).toHaveBeenCalledOnce();
  });
});
