import { describe, expect, it } from 'vitest';

import { linkBanner, linkStatusText, type LinkState } from './link';

const down: LinkState = { connection: 'closed', connectionMessage: 'Rig connection closed: connection lost (1006)', refusedOrigin: null, gatewayUrl: 'ws://127.0.0.1:9765/ws' };
const refused: LinkState = { ...down, connectionMessage: "The rig's gateway refused this page's origin http://127.0.0.1:9500. Add it…", refusedOrigin: 'http://127.0.0.1:9500' };

describe('link words', () => {
  it('says nothing while the link is up or still opening', () => {
    expect(linkBanner({ ...down, connection: 'open' }, { hadRig: false, therapist: true })).toBeNull();
    expect(linkBanner({ ...down, connection: 'connecting' }, { hadRig: false, therapist: true })).toBeNull();
  });

  it('names the refused origin to the therapist, with how to fix it', () => {
    const b = linkBanner(refused, { hadRig: false, therapist: true });
    expect(b?.text).toContain('http://127.0.0.1:9500');
    expect(b?.detail).toContain('DUET_GATEWAY_ALLOWED_ORIGINS');
  });

  it('gives the subject calm words and no configuration detail', () => {
    for (const link of [refused, down]) {
      const b = linkBanner(link, { hadRig: false, therapist: false });
      expect(b?.text).toMatch(/wait for your therapist/);
      expect(b?.text).not.toMatch(/origin|gateway|DUET_/);
      expect(b?.detail).toBeNull();
    }
  });

  it('says where it tried when the gateway cannot be reached', () => {
    const b = linkBanner(down, { hadRig: false, therapist: true });
    expect(b?.text).toBe("Cannot reach the rig's gateway at ws://127.0.0.1:9765/ws. Is it running? Retrying…");
    expect(b?.detail).toContain('1006');
  });

  it('says the rig is in its safe state once a view that had it loses it', () => {
    expect(linkBanner(down, { hadRig: true, therapist: false })?.text).toMatch(/safe state/);
  });

  it('header status: offline while closed, the detail only for the therapist', () => {
    expect(linkStatusText(down, { detail: true, rigName: 'Simulator' })).toBe('Rig offline — Rig connection closed: connection lost (1006)');
    expect(linkStatusText(down, { detail: false, rigName: 'Simulator' })).toBe('Rig offline');
    expect(linkStatusText({ ...down, connection: 'open' }, { detail: false, rigName: 'Simulator' })).toBe('Simulator');
    expect(linkStatusText({ ...down, connection: 'connecting' }, { detail: true, rigName: 'x' })).toBe('Connecting…');
  });
});
