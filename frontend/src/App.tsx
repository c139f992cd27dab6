import { Navigate, Route, Routes, useParams } from 'react-router';

import { AuthProvider, RequireAuth } from './auth';
import { AppShell } from './components/AppShell';
import { CohortPage } from './pages/CohortPage';
import { ConsolePage } from './pages/ConsolePage';
import { GlossaryPage } from './pages/GlossaryPage';
import { LoginPage } from './pages/LoginPage';
import { NotFoundPage } from './pages/NotFoundPage';
import { SessionReportPage } from './pages/SessionReportPage';
import { SubjectDashboardPage } from './pages/SubjectDashboardPage';
import { SubjectFormPage } from './pages/SubjectFormPage';
import { SubjectListPage } from './pages/SubjectListPage';
import { TrainingPage } from './pages/TrainingPage';

/** A fresh form per subject (and for "new"), so no state leaks between them. */
function SubjectFormRoute() {
  const { id } = useParams();
  return <SubjectFormPage key={id ?? 'new'} />;
}

/** Routes; the backend answers every non-API path with index.html, so deep links work. */
export function App() {
  return (
    <AuthProvider>
      <Routes>
        <Route path="/login" element={<LoginPage />} />
        <Route element={<RequireAuth />}>
          <Route path="/train" element={<TrainingPage />} />
          <Route path="/train/:rig" element={<TrainingPage />} />
          <Route element={<AppShell />}>
            <Route path="/console" element={<ConsolePage />} />
            <Route index element={<Navigate to="/subjects" replace />} />
            <Route path="/subjects" element={<SubjectListPage />} />
            <Route path="/subjects/new" element={<SubjectFormRoute />} />
            <Route path="/subjects/:id" element={<SubjectFormRoute />} />
            <Route path="/subjects/:id/progress" element={<SubjectDashboardPage />} />
            <Route path="/sessions/:id/report" element={<SessionReportPage />} />
            <Route path="/cohorts" element={<CohortPage />} />
            <Route path="/glossary" element={<GlossaryPage />} />
            <Route path="*" element={<NotFoundPage />} />
          </Route>
        </Route>
      </Routes>
    </AuthProvider>
  );
}
