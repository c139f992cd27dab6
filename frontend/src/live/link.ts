/** Words for the live link (the gateway websocket) on the pages (pure, unit-tested). */
/** The live link as the pages see it (a slice of LiveSnapshot). */
export interface LinkState {
  connection: string;
  connectionMessage: string | null;
  refusedOrigin: string | null;
  gatewayUrl: string | null;
}

/**
 * What the training view's banner says while the live link is down, or null
 * while it is up. The subject gets calm plain words; the therapist (anyone
 * who may start a session) also gets what is wrong and how to fix it.
 * `hadRig`: this view had the rig and lost it; the gateway then holds the
 * rig in its safe state (it pauses with both handles free when its last
 * viewer goes), so that is what it says.
 */
export function linkBanner(link: LinkState, opts: { hadRig: boolean; therapist: boolean }): { text: string; detail: string | null } | null {
  if (link.connection !== 'closed') return null;
  const detail = opts.therapist ? link.connectionMessage : null;
  if (link.refusedOrigin !== null) {
    return opts.therapist
      ? {
          text: `The rig's gateway refused this page's origin ${link.refusedOrigin}.`,
          detail:
            'Add it to DUET_GATEWAY_ALLOWED_ORIGINS (comma-separated) where the gateway runs, then restart the gateway. ' +
            "Unset, the gateway allows the backend's own address from DUET_BACKEND_URL (as 127.0.0.1 and localhost), which is what make run uses.",
        }
      : { text: 'The rig is not connected to this screen yet. Please wait for your therapist.', detail: null };
  }
  if (opts.hadRig) return { text: 'Connection lost — the rig is in its safe state. Reconnecting…', detail };
  if (!opts.therapist) return { text: 'Waiting for the rig… Please wait for your therapist.', detail: null };
  const where = link.gatewayUrl ? ` at ${link.gatewayUrl}` : '';
  return { text: `Cannot reach the rig's gateway${where}. Is it running? Retrying…`, detail };
}

/**
 * The one-line link status in a page header: the rig's name when connected,
 * "Rig offline" (with why, when `detail`: the console) while the link is down.
 */
export function linkStatusText(link: LinkState, opts: { detail: boolean; rigName: string }): string {
  if (link.connection === 'open') return opts.rigName;
  if (link.connection === 'closed') {
    if (!opts.detail) return 'Rig offline';
    return `Rig offline — ${link.connectionMessage ?? 'not connected'}`;
  }
  if (link.connection === 'incompatible') return link.connectionMessage ?? 'Incompatible rig';
  return 'Connecting…';
}
