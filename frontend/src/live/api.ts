/**
 * The REST calls the live pages need, through the generated client (no
 * hand-written fetches). Short names here rather than in ../api/client.ts so
 * parallel work on that file does not collide; fold them in later if wanted.
 */
export {
  abortSession,
  clientConfig as readClientConfig,
  createSession,
  getSession,
  listRejectedUploads,
  listRigs,
  listSubjectSessions,
  websocketTicket as createWsTicket,
} from '../api/generated/sdk.gen';
export type {
  ClientConfig,
  RigOut as Rig,
  RigRejectedOut as RejectedUploads,
  SessionOut as Session,
  WebsocketTicket,
} from '../api/generated/types.gen';

import { call } from '../api/client';
import { clientConfig, websocketTicket } from '../api/generated/sdk.gen';

/** Append a ticket to a websocket URL. */
export function withTicket(url: string, ticket: string): string {
  const u = new URL(url);
  u.searchParams.set('ticket', ticket);
  return u.toString();
}

/** Where to connect, and for how long its ticket is good (the client renews before then). */
export interface GatewayTarget {
  url: string;
  expiresInS?: number;
}

/**
 * Where to open the gateway websocket: a fresh ticket from the backend when it
 * issues one, else the configured URL as is (development: the gateway lets
 * loopback clients in without one). Never taken from the page URL: a link must
 * not be able to point the stop button at another rig.
 */
export async function resolveGatewayUrl(): Promise<GatewayTarget> {
  const ticket = await call(websocketTicket());
  if (ticket.ok && ticket.data.ws_url) {
    return { url: withTicket(ticket.data.ws_url, ticket.data.ticket), expiresInS: ticket.data.expires_in_s };
  }
  const config = await call(clientConfig());
  if (config.ok) return { url: config.data.gateway_ws_url };
  throw new Error(config.error.message);
}

/** A fresh ticket for the open connection (`renew`), or null when none is issued. */
export async function renewTicket(): Promise<{ ticket: string; expiresInS: number } | null> {
  const ticket = await call(websocketTicket());
  return ticket.ok ? { ticket: ticket.data.ticket, expiresInS: ticket.data.expires_in_s } : null;
}
