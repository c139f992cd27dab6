/** React glue: one LiveClient per page, its slow snapshot as state. */
import { useEffect, useState, useSyncExternalStore } from 'react';

import { renewTicket, resolveGatewayUrl } from './api';
import { LiveClient, type LiveClientOptions, type LiveSnapshot } from './client';

/** The page's client (or an injected one, which the caller owns: tests). */
export function useLiveClient(injected?: LiveClient, url: LiveClientOptions['url'] = resolveGatewayUrl): LiveClient {
  const [client] = useState(() => injected ?? new LiveClient({ url, renew: renewTicket }));
  useEffect(() => {
    if (injected) return;
    client.start();
    return () => client.stop();
  }, [client, injected]);
  return client;
}

export function useLiveSnapshot(client: LiveClient): LiveSnapshot {
  return useSyncExternalStore(client.subscribe, client.getSnapshot);
}

/**
 * Seconds left in the current step, ticking locally (4 Hz) between state
 * messages: end = state.t + countdown_s on the gateway clock, "now" = the
 * newest sample's time.
 */
export function useCountdown(client: LiveClient, snap: LiveSnapshot): number | null {
  const st = snap.state;
  const left = st?.protocol.countdown_s ?? null;
  const end = st && left !== null ? st.t + left : null;
  const [now, setNow] = useState(() => client.ring.lastTime);
  useEffect(() => {
    if (end === null) return;
    setNow(client.ring.lastTime);
    const id = setInterval(() => setNow(client.ring.lastTime), 250);
    return () => clearInterval(id);
  }, [client, end]);
  if (end === null || st === null) return null;
  const ref = Number.isFinite(now) && now >= st.t ? now : st.t;
  return Math.max(0, end - ref);
}
