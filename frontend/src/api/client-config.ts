import type { CreateClientConfig } from './generated/client.gen';

/**
 * Initial configuration of the generated API client.
 *
 * - Same origin: the backend serves this app at `/` and the API at `/api/v1`
 *   (in development the Vite dev server proxies `/api` to the backend).
 * - `credentials: 'include'`: the backend keeps the session in an HttpOnly,
 *   SameSite=Strict cookie set on login; the browser must send it back.
 */
export const createClientConfig: CreateClientConfig = (config) => ({
  ...config,
  baseUrl: '',
  credentials: 'include',
});
