// Builds the static page into dist/: index.html + app.js, one classic (IIFE) script, because
// browsers refuse ES modules from file:// and mvgsr-report inlines the script into report.html.
import { build } from 'esbuild';
import { copyFile, mkdir } from 'node:fs/promises';
import { fileURLToPath } from 'node:url';
import path from 'node:path';

const root = path.dirname(path.dirname(fileURLToPath(import.meta.url)));
const dist = path.join(root, 'dist');
await mkdir(dist, { recursive: true });
const result = await build({
  entryPoints: [path.join(root, 'src/main.js')],
  bundle: true,
  format: 'iife',
  target: ['es2020', 'chrome100', 'firefox100', 'safari15'],
  minify: true,
  legalComments: 'none',
  loader: { '.vert': 'text', '.frag': 'text' },
  outfile: path.join(dist, 'app.js'),
  metafile: true,
  logLevel: 'warning',
});
await copyFile(path.join(root, 'index.html'), path.join(dist, 'index.html'));
const bytes = result.metafile.outputs[Object.keys(result.metafile.outputs)[0]].bytes;
console.log(`web: dist/index.html + dist/app.js (${(bytes / 1024).toFixed(0)} KiB)`);
