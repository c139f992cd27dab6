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
        errors={{ height_cm: 'Height must be at most 250\u00a0cm' }}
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
    expect(error.textContent).toContain('Height must be at most 250\u00a0cm');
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

  it('checks values itself first, in words, without asking the server', async () => {
    const fetchMock = vi.fn<(request: Request) => Promise<Response>>();
    vi.stubGlobal('fetch', fetchMock);
    renderNewSubject();
    fireEvent.change(screen.getByTestId('field-code'), { target: { value: 'S 001' } });
    fireEvent.change(screen.getByTestId('field-height_cm'), { target: { value: '999' } });
    fireEvent.click(screen.getByTestId('subject-save'));

    expect((await screen.findByTestId('error-height_cm')).textContent).toBe('Height must be at most 250\u00a0cm');
    expect(screen.getByTestId('error-code').textContent).toBe("Code may use letters, digits, '-' and '_' (up to 32 characters)");
    expect(document.activeElement).toBe(screen.getByTestId('field-code'));
    expect(fetchMock).not.toHaveBeenCalled();
  });

  it('sends numbers and nulls, and shows the 422 field messages inline in words', async () => {
    const fetchMock = vi.fn<(request: Request) => Promise<Response>>(async () =>
      jsonResponse(422, {
        error: {
          status: 422,
          code: 'validation_error',
          message: 'Range of motion outside what the rig can do',
          fields: {
            rom_left_max_deg: '170° lies outside what the rig can do [-30, 150]°',
            height_cm: 'Input should be less than or equal to 250',
          },
          issues: [{ field: 'height_cm', type: 'less_than_equal', limits: { le: 250 } }],
        },
      }),
    );
    vi.stubGlobal('fetch', fetchMock);
    renderNewSubject();

    fireEvent.change(screen.getByTestId('field-code'), { target: { value: 'S-001' } });
    fireEvent.change(screen.getByTestId('field-height_cm'), { target: { value: '200' } });
    fireEvent.change(screen.getByTestId('field-rom_left_min_deg'), { target: { value: '0' } });
    fireEvent.change(screen.getByTestId('field-rom_left_max_deg'), { target: { value: '170' } });
    fireEvent.click(screen.getByTestId('subject-save'));

    const error = await screen.findByTestId('error-rom_left_max_deg');
    expect(error.textContent).toBe('Left maximum: 170° lies outside what the rig can do [-30, 150]°');
    expect(screen.getByTestId('error-height_cm').textContent).toBe('Height must be at most 250\u00a0cm');
    expect(screen.queryByTestId('form-error')).toBeNull();

    expect(fetchMock).toHaveBeenCalledTimes(1);
    const request = fetchMock.mock.calls[0]![0];
    expect(request.method).toBe('POST');
    expect(new URL(request.url).pathname).toBe('/api/v1/subjects');
    expect(request.credentials).toBe('include');
    const body = (await request.json()) as Record<string, unknown>;
    expect(body.code).toBe('S-001');
    expect(body.height_cm).toBe(200);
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
