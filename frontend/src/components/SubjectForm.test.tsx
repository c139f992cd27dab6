import { fireEvent, render, screen, waitFor } from '@testing-library/react';
import { MemoryRouter, Route, Routes } from 'react-router';
import { describe, expect, it, vi } from 'vitest';

import { SubjectFormPage } from '../pages/SubjectFormPage';
import { emptyFormValues } from '../pages/subjectForm';
import { SubjectForm } from './SubjectForm';

function jsonResponse(status: number, body: unknown): Response {
  return new Response(JSON.stringify(body), { status, headers: { 'Content-Type': 'application/json' } });
}

describe('SubjectForm', () => {
  it('shows an error next to its field, wired for assistive technology', () => {
    render(
      <SubjectForm
        values={{ ...emptyFormValues(), code: 'S-001', height_cm: '999' }}
        errors={{ height_cm: 'Input should be less than or equal to 250' }}
        formError={null}
        busy={false}
        submitLabel="Create subject"
        onChange={() => {}}
        onSubmit={() => {}}
      />,
    );
    const input = screen.getByLabelText('Height (cm)');
    expect(input).toBe(screen.getByTestId('field-height_cm'));
    expect(input.getAttribute('aria-invalid')).toBe('true');
    const error = screen.getByTestId('error-height_cm');
    expect(error.textContent).toContain('Input should be less than or equal to 250');
    expect(input.getAttribute('aria-describedby')).toContain(error.id);
    expect(screen.queryByTestId('error-code')).toBeNull();
    expect(screen.queryByTestId('form-error')).toBeNull();
  });
});

describe('SubjectFormPage', () => {
  function renderNewSubject() {
    return render(
      <MemoryRouter initialEntries={['/subjects/new']}>
        <Routes>
          <Route path="/subjects/new" element={<SubjectFormPage />} />
          <Route path="/subjects/:id" element={<p>edit page</p>} />
        </Routes>
      </MemoryRouter>,
    );
  }

  it('sends numbers and nulls, and shows the 422 field messages inline', async () => {
    const fetchMock = vi.fn<(request: Request) => Promise<Response>>(async () =>
      jsonResponse(422, {
        error: {
          status: 422,
          code: 'validation_error',
          message: 'Invalid subject',
          fields: { height_cm: 'Input should be less than or equal to 250' },
        },
      }),
    );
    vi.stubGlobal('fetch', fetchMock);
    renderNewSubject();

    fireEvent.change(screen.getByTestId('field-code'), { target: { value: 'S-001' } });
    fireEvent.change(screen.getByTestId('field-height_cm'), { target: { value: '999' } });
    fireEvent.click(screen.getByTestId('subject-save'));

    const error = await screen.findByTestId('error-height_cm');
    expect(error.textContent).toContain('Input should be less than or equal to 250');
    expect(screen.queryByTestId('form-error')).toBeNull();

    expect(fetchMock).toHaveBeenCalledTimes(1);
    const request = fetchMock.mock.calls[0]![0];
    expect(request.method).toBe('POST');
    expect(new URL(request.url).pathname).toBe('/api/v1/subjects');
    expect(request.credentials).toBe('include');
    const body = (await request.json()) as Record<string, unknown>;
    expect(body.code).toBe('S-001');
    expect(body.height_cm).toBe(999);
    expect(body.weight_kg).toBeNull();
  });

  it('shows the 409 duplicate-code message on the code field', async () => {
    vi.stubGlobal(
      'fetch',
      vi.fn(async () => jsonResponse(409, { error: { status: 409, code: 'conflict', message: 'Code S-001 is already in use.' } })),
    );
    renderNewSubject();
    fireEvent.change(screen.getByTestId('field-code'), { target: { value: 'S-001' } });
    fireEvent.click(screen.getByTestId('subject-save'));

    await waitFor(() => expect(screen.getByTestId('error-code').textContent).toContain('Code S-001 is already in use.'));
    expect(screen.getByTestId('field-code').getAttribute('aria-invalid')).toBe('true');
  });
});
