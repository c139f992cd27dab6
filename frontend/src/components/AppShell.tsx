import { NavLink, Outlet } from 'react-router';

import { useAuth, useUser } from '../auth';

const ROLE_LABELS: Record<string, string> = { admin: 'Administrator', therapist: 'Therapist', subject: 'Subject' };

/**
 * Header (brand, navigation, signed-in user, sign out) around the signed-in pages.
 * Staff see the clinic's pages (Users, Rigs and Audit only for an administrator); the person
 * training sees only their training view and their account.
 */
export function AppShell() {
  const user = useUser();
  const { signOut } = useAuth();
  const staff = user.role !== 'subject';

  return (
    <div className="shell">
      <a className="skip-link" href="#main">
        Skip to content
      </a>
      <header className="shell__header">
        <span className="brand">Duet</span>
        <nav aria-label="Main" className="shell__nav">
          {staff ? (
            <>
              <NavLink to="/subjects" end={false}>
                Subjects
              </NavLink>
              <NavLink to="/cohorts">Cohorts</NavLink>
              <NavLink to="/console">Console</NavLink>
              <NavLink to="/train">Training view</NavLink>
              <NavLink to="/glossary">Glossary</NavLink>
              {user.role === 'admin' ? (
                <>
                  <NavLink to="/users">Users</NavLink>
                  <NavLink to="/rigs">Rigs</NavLink>
                  <NavLink to="/audit">Audit</NavLink>
                </>
              ) : null}
            </>
          ) : (
            <NavLink to="/train">My training</NavLink>
          )}
        </nav>
        <div className="shell__user">
          <span data-testid="current-user">
            <span className="shell__user-name" title={user.email}>
              {user.full_name || user.email}
            </span>{' '}
            <span className="badge">{ROLE_LABELS[user.role] ?? user.role}</span>
          </span>
          <NavLink to="/account" className="button" data-testid="account-link">
            Account
          </NavLink>
          <button type="button" className="button" data-testid="logout" onClick={() => void signOut()}>
            Sign out
          </button>
        </div>
      </header>
      <main id="main" className="shell__main" tabIndex={-1}>
        <Outlet />
      </main>
    </div>
  );
}
