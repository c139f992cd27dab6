import type { SetURLSearchParams } from 'react-router';

/** Set one query parameter (or remove it, given ''), replacing the history entry: a page's filters live in its URL. */
export function setSearchParam(setParams: SetURLSearchParams, key: string, value: string): void {
  setParams(
    (prev) => {
      const next = new URLSearchParams(prev);
      if (value) next.set(key, value);
      else next.delete(key);
      return next;
    },
    { replace: true },
  );
}
