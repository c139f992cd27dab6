import { Navigate, Route, Routes, useParams } from 'react-router';

import { AuthProvider, RequireAuth, RequireRole, landingFor, useUser } from './auth';
import { AppShell } from './components/AppShell';
import { AccountPage } from './pages/AccountPage';
import { AuditPage } from './pages/AuditPage';
import { CohortPage } from './pages/CohortPage';
import { ConsolePage } from './pages/ConsolePage';
import { GlossaryPage } from './pages/GlossaryPage';
import { LoginPage } from './pages/LoginPage';
import { NotFoundPage } from './pages/NotFoundPage';
import { RigsPage } from './pages/RigsPage';
import { SessionReportPage } from './pages/SessionReportPage';
import { SubjectDashboardPage } from './pages/SubjectDashboardPage';
import { SubjectFormPage } from './pages/SubjectFormPage';
import { SubjectListPage } from './pages/SubjectListPage';
import { TrainingPage } from './pages/TrainingPage';
import { UsersPage } from './pages/UsersPage';

/** A fresh form per subject (and for "new"), so no state leaks between them. */
function SubjectFormRoute() {
  const { id } = useParams();
  return <SubjectFormPage key={id ?? 'new'} />;
}

/** The old progress address: the subject page is now /subjects/:id. */
function ProgressRedirect() {
  const { id } = useParams();
  return <Navigate to={`/subjects/${id ?? ''}`} replace />;
}

/** Where "/" goes: a subject-role user to their training view, staff to the subject list. */
function Home() {
  return <Navigate to={landingFor(useUser())} replace />;
}

/**
 * The training view. A subject-role user not yet linked to a subject record has
 * nothing to train: a plain page says so instead of a rig view.
 */
function TrainingRoute() {
  const user = useUser();
  if (user.role === 'subject' && !user.subject) {
    return (
      <main className="page-status page-status--plain" data-testid="not-linked">
        <h1>Duet</h1>
        <p>Your account is not linked to a training record yet. Please ask your therapist.</p>
      </main>
    );
  }
  return <TrainingPage />;
}

/** Routes; the backend answers every non-API path with index.html, so deep links work. */
export function App() {
  return (
    <AuthProvider>
      <Routes>
        <Route path="/login" element={<LoginPage />} />
        <Route element={<RequireAuth />}>
          <Route index element={<Home />} />
          <Route path="/train" element={<TrainingRoute />} />
          <Route path="/train/:rig" element={<TrainingRoute />} />
          <Route element={<AppShell />}>
            {/* Every role: their own password. */}
            <Route path="/account" element={<AccountPage />} />
            {/* Staff only: a subject-role user is sent to /train. */}
            <Route element={<RequireRole roles={['admin', 'therapist']} />}>
              <Route path="/console" element={<ConsolePage />} />
              <Route path="/subjects" element={<SubjectListPage />} />
              <Route path="/subjects/new" element={<SubjectFormRoute />} />
              <Route path="/subjects/:id" element={<SubjectDashboardPage />} />
              <Route path="/subjects/:id/edit" element={<SubjectFormRoute />} />
              <Route path="/subjects/:id/progress" element={<ProgressRedirect />} />
              <Route path="/sessions/:id/report" element={<SessionReportPage />} />
              <Route path="/cohorts" element={<CohortPage />} />
              <Route path="/glossary" element={<GlossaryPage />} />
              <Route element={<RequireRole roles={['admin']} />}>
                <Route path="/users" element={<UsersPage />} />
                <Route path="/rigs" element={<RigsPage />} />
                <Route path="/audit" element={<AuditPage />} />
              </Route>
              <Route path="*" element={<NotFoundPage />} />
            </Route>
          </Route>
        </Route>
      </Routes>
    </AuthProvider>
  );
}
