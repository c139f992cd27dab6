import { defineConfig } from '@hey-api/openapi-ts';

// `npm run generate` regenerates src/api/generated from openapi.json.
// openapi.json comes from the backend: `.venv/bin/python -m backend openapi > frontend/openapi.json`.
// The output is committed so that `npm run build` needs no Python.
export default defineConfig({
  input: './openapi.json',
  output: {
    path: './src/api/generated',
    postProcess: [],
  },
  plugins: [
    {
      name: '@hey-api/client-fetch',
      // Called once when the generated client is created: base URL and cookies.
      // The path is written verbatim into generated/client.gen.ts, so it is relative to it.
      runtimeConfigPath: '../client-config',
      baseUrl: false,
    },
    '@hey-api/typescript',
    '@hey-api/sdk',
  ],
});
