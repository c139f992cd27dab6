import { vi } from 'vitest';

export function jsonResponse(status: number, body: unknown, headers: Record<string, string> = {}): Response {
  return new Response(status === 204 ? null : JSON.stringify(body), { status, headers: { 'Content-Type': 'application/json', ...headers } });
}

export interface Seen {
  method: string;
  path: string;
  body: unknown;
}

type Handler = (req: Seen) => Response | undefined;

/**
 * A fake backend for page tests: `handler` answers what it knows (undefined: 404).
 * Returns every request seen, with its parsed JSON body.
 */
export function stubFetch(handler: Handler): Seen[] {
  const seen: Seen[] = [];
  vi.stubGlobal(
    'fetch',
    vi.fn(async (request: Request) => {
      const text = request.method === 'GET' ? '' : await request.text();
      const req = { method: request.method, path: new URL(request.url).pathname, body: text ? (JSON.parse(text) as unknown) : null };
      seen.push(req);
      return handler(req) ?? jsonResponse(404, { error: { status: 404, code: 'not_found', message: 'Not found' } });
    }),
  );
  return seen;
}
