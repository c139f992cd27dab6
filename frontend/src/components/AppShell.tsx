import { NavLink, Outlet } from 'react-router';

import { useAuth, useUser } from '../auth';

const ROLE_LABELS: Record<string, string> = { admin: 'Administrator', therapist: 'Therapist', subject: 'Subject' };

/** Header (brand, navigation, signed-in user, sign out) around the signed-in pages. */
export function AppShell() {
  const user = useUser();
  const { signOut } = useAuth();

  return (
    <div className="shell">
      <a className="skip-link" href="#main">
        Skip to content
      </a>
      <header className="shell__header">
        <span className="brand">Duet</span>
        <nav aria-label="Main" className="shell__nav">
          <NavLink to="/subjects" end={false}>
            Subjects
          </NavLink>
          <NavLink to="/cohorts">Cohorts</NavLink>
          <NavLink to="/console">Console</NavLink>
          <NavLink to="/train">Training</NavLink>
        </nav>
        <div className="shell__user">
          <span data-testid="current-user">
            <span className="shell__user-name" title={user.email}>
              {user.full_name || user.email}
            </span>{' '}
            <span className="badge">{ROLE_LABELS[user.role] ?? user.role}</span>
          </span>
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
