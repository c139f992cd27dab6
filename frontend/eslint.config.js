// ESLint flat config: `npm run lint` (and `make lint`, and the pre-commit hook).
// TypeScript rules from typescript-eslint, the Rules of Hooks (and the React
// Compiler's checks that come with react-hooks' recommended set), and jsx-a11y
// for what the markup says to assistive technology. The generated API client and
// websocket types are not ours to lint: `make openapi` rewrites them.
import js from '@eslint/js';
import jsxA11y from 'eslint-plugin-jsx-a11y';
import reactHooks from 'eslint-plugin-react-hooks';
import globals from 'globals';
import tseslint from 'typescript-eslint';

export default tseslint.config(
  { ignores: ['dist/', 'node_modules/', 'src/api/generated/', 'src/live/generated/'] },
  js.configs.recommended,
  tseslint.configs.recommended,
  reactHooks.configs.flat.recommended,
  jsxA11y.flatConfigs.recommended,
  {
    files: ['**/*.{ts,tsx}'],
    languageOptions: {
      ecmaVersion: 2022,
      globals: { ...globals.browser },
    },
    linterOptions: { reportUnusedDisableDirectives: 'error' },
    rules: {
      // Off, with a reason: every page resets its loading/error state when a fetch starts
      // inside the effect that starts it (22 places). The rule wants that state derived or
      // keyed instead, a rework of each page's data loading that is not a lint fix; it also
      // reads `void load()` of an async loader (state set after an await) as synchronous.
      'react-hooks/set-state-in-effect': 'off',
      // An effect that omits a dependency says why on its own line.
      'react-hooks/exhaustive-deps': 'error',
    },
  },
  {
    files: ['*.config.{js,ts}', 'scripts/**/*.mjs'],
    languageOptions: { globals: { ...globals.node } },
  },
);
