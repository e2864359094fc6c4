// Fixture helper: copies a standard 3DGS PLY (all-float properties, as mvgsr writes it) and fills
// its f_rest_* with deterministic pseudo-random values in ±0.15 (trained models reach ~0.18), so
// the browser tests exercise view-dependent colour up to SH degree 3 even on a short training run.
// Usage: node make_sh_model.mjs in.ply out.ply
import { readFileSync, writeFileSync } from 'node:fs';

const [src, dst] = process.argv.slice(2);
const bytes = readFileSync(src);
const end = bytes.indexOf('end_header\n') + 'end_header\n'.length;
const header = bytes.subarray(0, end).toString('latin1').split('\n');
const names = header.filter((l) => l.startsWith('property ')).map((l) => l.split(' ')[2]);
if (header.some((l) => l.startsWith('property ') && !l.startsWith('property float ')))
  throw new Error(`${src}: expected float properties only`);
const rest = names.map((n, i) => (n.startsWith('f_rest_') ? i : -1)).filter((i) => i >= 0);
if (rest.length !== 45) throw new Error(`${src}: SH degree 3 expected, got ${rest.length} f_rest`);
const body = new Float32Array(bytes.buffer.slice(bytes.byteOffset + end));
let state = 12345;
const rand = () => {
  state = (Math.imul(state, 1103515245) + 12345) >>> 0;
  return state / 2 ** 32;
};
const stride = names.length;
for (let i = 0; i < body.length / stride; i++)
  for (const j of rest) body[i * stride + j] = 0.3 * (rand() - 0.5);
writeFileSync(dst, Buffer.concat([bytes.subarray(0, end), Buffer.from(body.buffer)]));
