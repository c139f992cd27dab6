// Websocket message types from the gateway's JSON Schemas (frontend/ws-schema.json,
// written by `python -m contracts schema`): src/live/generated/messages.ts (types,
// by json-schema-to-typescript) and src/live/generated/constants.ts (values).
// `npm run generate` (and so `make openapi`) runs it; tests/contracts checks that
// the committed output is what it produces.
//
//   node scripts/generate-ws.mjs [SCHEMA [OUTDIR]]
import { readFileSync, writeFileSync, mkdirSync } from 'node:fs';
import { dirname, join } from 'node:path';
import { fileURLToPath } from 'node:url';
import { compile } from 'json-schema-to-typescript';

const here = dirname(fileURLToPath(import.meta.url));
const schemaPath = process.argv[2] ?? join(here, '..', 'ws-schema.json');
const outDir = process.argv[3] ?? join(here, '..', 'src', 'live', 'generated');

const BANNER = `// Generated from frontend/ws-schema.json (contracts/ws.py) by scripts/generate-ws.mjs.
// Do not edit: change the pydantic models and run \`make openapi\`.
`;

// pydantic titles every property ("Crc Errors"); json-schema-to-typescript would
// declare a type per title. Only the models' own titles name types.
function untitled(node, keep) {
  if (Array.isArray(node)) return node.map((n) => untitled(n, false));
  if (node === null || typeof node !== 'object') return node;
  const out = {};
  for (const [key, value] of Object.entries(node)) {
    if (key === 'title' && !keep) continue;
    if (key === '$defs') {
      out[key] = Object.fromEntries(Object.entries(value).map(([k, v]) => [k, untitled(v, true)]));
    } else if (key === 'default' || key === 'const' || key === 'enum') {
      out[key] = value;
    } else {
      out[key] = untitled(value, false);
    }
  }
  return out;
}

const options = {
  bannerComment: '',
  additionalProperties: false,
  unreachableDefinitions: true,
  style: { singleQuote: true, printWidth: 120 },
};

const bundle = JSON.parse(readFileSync(schemaPath, 'utf8'));
const server = await compile(untitled(bundle.server, false), 'ServerMessage', options);
const client = await compile(untitled(bundle.client, false), 'ClientMessage', options);

mkdirSync(outDir, { recursive: true });
writeFileSync(
  join(outDir, 'messages.ts'),
  `${BANNER}// Schema version ${bundle.schema_version}.\n\n// ---- gateway → browser\n\n${server}\n// ---- browser → gateway\n\n${client}`,
);
const constants = Object.entries(bundle.constants)
  .map(([name, value]) => `export const ${name} = ${JSON.stringify(value)} as const;\n`)
  .join('');
writeFileSync(join(outDir, 'constants.ts'), `${BANNER}\n${constants}`);
