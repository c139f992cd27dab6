import { createContext, useCallback, useContext, useEffect, useMemo, useState, type ReactNode } from 'react';
import { Navigate, Outlet, useLocation, useNavigate } from 'react-router';

import { call, logout as apiLogout, onUnauthorized, readSession, type Me } from './api/client';

type AuthState =
  | { status: 'loading' }
  | { status: 'signed-in'; user: Me }
  | { status: 'signed-out' }
  | { status: 'error'; message: string };

interface AuthContextValue {
  state: AuthState;
  /** Called by the login page with the user from the login response. */
  signedIn: (user: Me) => void;
  signOut: () => Promise<void>;
  /** Re-ask the server who we are (GET /auth/session). */
  refresh: () => Promise<void>;
}

/** Exported for tests that render a page as a given user; pages use the hooks. */
export const AuthContext = createContext<AuthContextValue | null>(null);

export function AuthProvider({ children }: { children: ReactNode }) {
  const [state, setState] = useState<AuthState>({ status: 'loading' });
  const navigate = useNavigate();

  // GET /auth/session, not /me: it answers 200 with user null when nobody is
  // signed in, so the login page has no "401" console error from this probe.
  const refresh = useCallback(async () => {
    const result = await call(readSession());
    if (result.ok) {
      const user = result.data.user;
      setState(user ? { status: 'signed-in', user } : { status: 'signed-out' });
    }
    else if (result.error.status === 401) setState({ status: 'signed-out' });
    else setState({ status: 'error', message: result.error.message });
  }, []);

  useEffect(() => {
    void refresh();
  }, [refresh]);

  // Any API call answering 401 means the session is gone: back to the login page.
  useEffect(
    () =>
      onUnauthorized(() => {
        setState({ status: 'signed-out' });
      }),
    [],
  );

  const signedIn = useCallback((user: Me) => setState({ status: 'signed-in', user }), []);

  const signOut = useCallback(async () => {
    await call(apiLogout());
    setState({ status: 'signed-out' });
    navigate('/login', { replace: true });
  }, [navigate]);

  const value = useMemo(() => ({ state, signedIn, signOut, refresh }), [state, signedIn, signOut, refresh]);
  return <AuthContext.Provider value={value}>{children}</AuthContext.Provider>;
}

export function useAuth(): AuthContextValue {
  const ctx = useContext(AuthContext);
  if (!ctx) throw new Error('useAuth must be used inside <AuthProvider>');
  return ctx;
}

/** The signed-in user, or null when there is none (or no <AuthProvider> above). */
export function useOptionalUser(): Me | null {
  const ctx = useContext(AuthContext);
  return ctx && ctx.state.status === 'signed-in' ? ctx.state.user : null;
}

/** The signed-in user; only valid below <RequireAuth>. */
export function useUser(): Me {
  const { state } = useAuth();
  if (state.status !== 'signed-in') throw new Error('useUser needs a signed-in user');
  return state.user;
}

/** Route guard: renders child routes for a signed-in user, else redirects to /login. */
export function RequireAuth() {
  const { state, refresh } = useAuth();
  const location = useLocation();

  switch (state.status) {
    case 'loading':
      return (
        <p className="page-status" role="status">
          Loading…
        </p>
      );
    case 'signed-out':
      return <Navigate to="/login" replace state={{ from: location.pathname + location.search }} />;
    case 'error':
      return (
        <div className="page-status" role="alert">
          <p>Could not check your session: {state.message}</p>
          <button type="button" className="button" onClick={() => void refresh()}>
            Try again
          </button>
        </div>
      );
    case 'signed-in':
      return <Outlet />;
  }
}
