import { Navigate, Route, Routes, useParams } from 'react-router';

import { AuthProvider, RequireAuth } from './auth';
import { AppShell } from './components/AppShell';
import { LoginPage } from './pages/LoginPage';
import { NotFoundPage } from './pages/NotFoundPage';
import { SubjectFormPage } from './pages/SubjectFormPage';
import { SubjectListPage } from './pages/SubjectListPage';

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
          <Route element={<AppShell />}>
            <Route index element={<Navigate to="/subjects" replace />} />
            <Route path="/subjects" element={<SubjectListPage />} />
            <Route path="/subjects/new" element={<SubjectFormRoute />} />
            <Route path="/subjects/:id" element={<SubjectFormRoute />} />
            <Route path="*" element={<NotFoundPage />} />
          </Route>
        </Route>
      </Routes>
    </AuthProvider>
  );
}
