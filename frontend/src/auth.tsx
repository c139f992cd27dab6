import { createContext, useCallback, useContext, useEffect, useMemo, useState, type ReactNode } from 'react';
import { Navigate, Outlet, useLocation, useNavigate } from 'react-router';

import {
  asSessionEnd,
  call,
  logout as apiLogout,
  onUnauthorized,
  readSession,
  sessionEndNotice,
  type Me,
  type Role,
} from './api/client';

/** Said on /account when the server asks for a new password first (after a reset). */
export const MUST_CHANGE_NOTICE = 'Please choose a new password before continuing.';

/** Where a user lands after signing in: the person training on the training view, staff on the subject list. */
export function landingFor(user: Me): string {
  return user.role === 'subject' ? '/train' : '/subjects';
}

type AuthState =
  | { status: 'loading' }
  | { status: 'signed-in'; user: Me }
  | { status: 'signed-out'; notice?: string }
  | { status: 'error'; message: string };

/** Said on the login page after "Sign out everywhere". */
export const SIGNED_OUT_EVERYWHERE_NOTICE = 'You were signed out on this and every other device.';

interface SignOutOptions {
  /** A sentence for the login page (e.g. why the user was signed out). */
  notice?: string;
  /** False when the server has already ended the login (sign out everywhere). */
  server?: boolean;
}

interface AuthContextValue {
  state: AuthState;
  /** Called by the login page with the user from the login response. */
  signedIn: (user: Me) => void;
  signOut: (options?: SignOutOptions) => Promise<void>;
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
      const { user, ended, ended_message: message } = result.data;
      const end = asSessionEnd(ended, message);
      if (user) setState({ status: 'signed-in', user });
      else setState(end ? { status: 'signed-out', notice: sessionEndNotice(end) } : { status: 'signed-out' });
    }
    else if (result.error.status === 401) setState({ status: 'signed-out' });
    else setState({ status: 'error', message: result.error.message });
  }, []);

  useEffect(() => {
    void refresh();
  }, [refresh]);

  // Any API call answering 401 means the session is gone: back to the login page,
  // which says how it ended when the server told (e.g. 30 minutes without activity).
  useEffect(
    () =>
      onUnauthorized((ended) => {
        setState(ended ? { status: 'signed-out', notice: sessionEndNotice(ended) } : { status: 'signed-out' });
      }),
    [],
  );

  const signedIn = useCallback((user: Me) => setState({ status: 'signed-in', user }), []);

  const signOut = useCallback(
    async ({ notice, server = true }: SignOutOptions = {}) => {
      if (server) await call(apiLogout());
      setState(notice ? { status: 'signed-out', notice } : { status: 'signed-out' });
      navigate('/login', { replace: true, state: notice ? { notice } : undefined });
    },
    [navigate],
  );

  const value = useMemo(() => ({ state, signedIn, signOut, refresh }), [state, signedIn, signOut, refresh]);
  return <AuthContext.Provider value={value}>{children}</AuthContext.Provider>;
}

export function useAuth(): AuthContextValue {
  const ctx = useContext(AuthContext);
  if (!ctx) throw new Error('useAuth must be used inside <AuthProvider>');
  return ctx;
}

/** The auth context, or null without an <AuthProvider> above (pages rendered alone in tests). */
export function useOptionalAuth(): AuthContextValue | null {
  return useContext(AuthContext);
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

/**
 * Route guard: renders child routes for a signed-in user, else redirects to /login.
 * A user who must change their password (the server answers 403
 * password_change_required everywhere else) is kept on /account until done.
 */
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
      return <Navigate to="/login" replace state={{ from: location.pathname + location.search, notice: state.notice }} />;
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
      if (state.user.must_change_password && location.pathname !== '/account') {
        return <Navigate to="/account" replace state={{ notice: MUST_CHANGE_NOTICE }} />;
      }
      return <Outlet />;
  }
}

/**
 * Route guard by role, below <RequireAuth>. A subject-role user reaching a staff
 * page goes to their training view; anyone else without the role sees a plain
 * "not allowed" page (e.g. a therapist at /users).
 */
export function RequireRole({ roles }: { roles: readonly Role[] }) {
  const user = useUser();
  if (roles.includes(user.role)) return <Outlet />;
  if (user.role === 'subject') return <Navigate to="/train" replace />;
  return (
    <section data-testid="not-allowed">
      <h1>Not allowed</h1>
      <p>This page is for administrators. Ask an administrator if you need a change here.</p>
    </section>
  );
}
