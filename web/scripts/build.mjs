// Bundles the page into OUTDIR (default dist/): app.js, app.css, index.html.
// Usage: [MIMU_NODE_MODULES=DIR] node scripts/build.mjs [OUTDIR]
// MIMU_NODE_MODULES: a node_modules folder elsewhere (the CMake build's own
// `npm ci`, so that the source tree stays clean); default web/node_modules.
import { copyFileSync, mkdirSync } from 'node:fs';
import { createRequire } from 'node:module';
import { dirname, join, resolve } from 'node:path';
import { fileURLToPath } from 'node:url';

const here = dirname(dirname(fileURLToPath(import.meta.url)));
const nm = process.env.MIMU_NODE_MODULES ? resolve(process.env.MIMU_NODE_MODULES) : '';
const { build } = createRequire(nm ? join(nm, 'x.js') : import.meta.url)('esbuild');
const out = resolve(process.argv[2] || join(here, 'dist'));
mkdirSync(out, { recursive: true });
await build({
  entryPoints: [join(here, 'src/main.js')],
  bundle: true,
  minify: true,
  format: 'esm',
  target: 'es2020',
  outfile: join(out, 'app.js'),
  nodePaths: nm ? [nm] : [],
  logLevel: 'warning',
});
copyFileSync(join(here, 'src/index.html'), join(out, 'index.html'));
console.log(`mimu web: bundled into ${out}`);
