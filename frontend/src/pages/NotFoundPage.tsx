import { Link } from 'react-router';

export function NotFoundPage() {
  return (
    <section>
      <h1>Page not found</h1>
      <p>
        <Link to="/subjects">Go to the subject list</Link>
      </p>
    </section>
  );
}
