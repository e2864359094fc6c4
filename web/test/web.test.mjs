// Browser tests of the web viewer and the mvgsr-report page, in Debian's headless Chromium with
// WebGL2 on SwiftShader. web/test/run.sh makes the fixture run (import → robustify → train →
// render → eval → mesh .glb → report) with the real binaries and points MVGSR_WEB_RUN at it.
//
// Agreement with mvgsr-render: the page renders test view 0007 at the camera's own size and the
// canvas is read back; PSNR against render/test/0007_rgb.png must be ≥ 40 dB for the .ply
// (measured 71–73 dB: a few pixels one 8-bit step off) and ≥ 35 dB for the report's compact model
// (f16 and int8 SH quantisation; measured 64–66 dB). 40 dB = RMS error 2.5/255.
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { readFileSync, writeFileSync, mkdirSync, existsSync, createReadStream, statSync } from 'node:fs';
import { createServer } from 'node:http';
import path from 'node:path';
import { pathToFileURL, fileURLToPath } from 'node:url';
import { launch, newPage, capture, readPng, psnr, coverage } from './helpers.mjs';

const here = path.dirname(fileURLToPath(import.meta.url));
const RUN = process.env.MVGSR_WEB_RUN;
const RUN_SH = process.env.MVGSR_WEB_RUN_SH; // the same model with random SH bands 1..3
const SHOTS = process.env.MVGSR_WEB_SHOTS || (RUN ? path.join(RUN, '..', 'screenshots') : '');
const INDEX = pathToFileURL(path.join(here, '..', 'dist', 'index.html')).href;
const VIEW = process.env.MVGSR_WEB_VIEW || '0007';
const PLY_MIN_PSNR = 40;
const REPORT_MIN_PSNR = 35;

let browser;
before(async () => {
  if (!RUN) throw new Error('MVGSR_WEB_RUN is not set: run web/test/run.sh');
  for (const r of [RUN, RUN_SH])
    if (!r || !existsSync(path.join(r, 'report', 'report.html'))) throw new Error(`${r}: no report/report.html`);
  mkdirSync(SHOTS, { recursive: true });
  browser = await launch();
});
after(async () => {
  await browser?.close();
});

/// Opens dist/index.html and feeds it files through the open-folder / open-files inputs.
async function openViewer(input, files) {
  const page = await newPage(browser);
  await page.goto(INDEX);
  await page.setInputFiles(input, files);
  await page.waitForFunction(() => window.mvgsr.app.loaded !== null);
  const summary = await page.evaluate(() => window.mvgsr.app.loaded);
  return { page, summary };
}

const reference = (run = RUN) => readPng(path.join(run, 'render', 'test', `${VIEW}_rgb.png`));

/// Rewrites the trained model the way other 3DGS tools lay out their files: no nx ny nz,
/// properties in another order, x y z as double, an extra uchar property nobody knows.
function otherToolPly(src, dst) {
  const bytes = readFileSync(src);
  const end = bytes.indexOf('end_header\n') + 'end_header\n'.length;
  const header = bytes.subarray(0, end).toString('latin1').split('\n');
  const n = Number(header.find((l) => l.startsWith('element vertex')).split(' ')[2]);
  const names = header.filter((l) => l.startsWith('property float ')).map((l) => l.split(' ')[2]);
  const col = Object.fromEntries(names.map((nm, i) => [nm, i]));
  const rest = names.filter((nm) => nm.startsWith('f_rest_'));
  const order = ['x', 'y', 'z', 'opacity', 'scale_0', 'scale_1', 'scale_2',
                 'rot_0', 'rot_1', 'rot_2', 'rot_3', 'f_dc_0', 'f_dc_1', 'f_dc_2', ...rest];
  const out = ['ply', 'format binary_little_endian 1.0', 'comment written like another tool',
               `element vertex ${n}`, 'property double x', 'property double y', 'property double z',
               ...order.slice(3).map((nm) => `property float ${nm}`), 'property uchar flags', 'end_header', ''];
  const head = Buffer.from(out.join('\n'), 'latin1');
  const stride = 3 * 8 + (order.length - 3) * 4 + 1;
  const body = Buffer.alloc(n * stride);
  const f = new Float32Array(bytes.buffer.slice(bytes.byteOffset + end, bytes.byteOffset + end + n * names.length * 4));
  for (let i = 0; i < n; i++) {
    let at = i * stride;
    for (const nm of order) {
      const v = f[i * names.length + col[nm]];
      if (nm === 'x' || nm === 'y' || nm === 'z') {
        body.writeDoubleLE(v, at);
        at += 8;
      } else {
        body.writeFloatLE(v, at);
        at += 4;
      }
    }
    body.writeUInt8(i & 255, at);
  }
  writeFileSync(dst, Buffer.concat([head, body]));
}

/// The first `n` Gaussians of a standard PLY as little-endian, big-endian and ascii PLYs, the
/// latter two with the properties in reverse order.
function plyVariants(src, n) {
  const bytes = readFileSync(src);
  const end = bytes.indexOf('end_header\n') + 'end_header\n'.length;
  const names = bytes.subarray(0, end).toString('latin1').split('\n')
    .filter((l) => l.startsWith('property float ')).map((l) => l.split(' ')[2]);
  const rows = [];
  for (let i = 0; i < n; i++)
    rows.push(names.map((_, k) => bytes.readFloatLE(end + 4 * (i * names.length + k))));
  const header = (format, order) => ['ply', `format ${format} 1.0`, `element vertex ${n}`,
    ...order.map((k) => `property float ${names[k]}`), 'end_header', ''].join('\n');
  const fwd = names.map((_, k) => k), rev = fwd.slice().reverse();
  const binary = (big, order) => {
    const body = Buffer.alloc(4 * n * names.length);
    rows.forEach((r, i) => order.forEach((k, j) => {
      const at = 4 * (i * names.length + j);
      if (big) body.writeFloatBE(r[k], at);
      else body.writeFloatLE(r[k], at);
    }));
    return Buffer.concat([Buffer.from(header(big ? 'binary_big_endian' : 'binary_little_endian', order)), body]);
  };
  const ascii = Buffer.from(header('ascii', rev) +
    rows.map((r) => rev.map((k) => r[k].toPrecision(9)).join(' ')).join('\n') + '\n');
  return { le: binary(false, fwd), be: binary(true, rev), ascii };
}

test('viewer: PLY parsing agrees across ascii, big- and little-endian files', { timeout: 60000 }, async () => {
  const v = plyVariants(path.join(RUN_SH, 'train', 'point_cloud.ply'), 64);
  const page = await newPage(browser);
  await page.goto(INDEX);
  const diff = await page.evaluate((files) => {
    const dec = (b64) => Uint8Array.from(atob(b64), (c) => c.charCodeAt(0));
    const m = Object.fromEntries(Object.entries(files).map(([k, b]) => [k, window.mvgsr.parseModel(dec(b), `${k}.ply`)]));
    let worst = 0;
    for (const k of ['be', 'ascii'])
      for (const f of ['positions', 'scales', 'rotations', 'opacities', 'sh']) {
        if (m[k][f].length !== m.le[f].length) return Infinity;
        for (let i = 0; i < m.le[f].length; i++)
          worst = Math.max(worst, Math.abs(m[k][f][i] - m.le[f][i]) / Math.max(1e-3, Math.abs(m.le[f][i])));
      }
    return { worst, count: m.ascii.count, degree: m.ascii.shDegree };
  }, Object.fromEntries(Object.entries(v).map(([k, b]) => [k, b.toString('base64')])));
  assert.equal(diff.count, 64);
  assert.equal(diff.degree, 3);
  assert.ok(diff.worst < 1e-6, `largest relative difference ${diff.worst}`);
  assert.deepEqual(page.errors, []);
  await page.close();
});

test('viewer: a run folder opened from file:// renders the trained model as mvgsr-render does', { timeout: 120000 }, async () => {
  const { page, summary } = await openViewer('#open-dir', RUN);
  assert.deepEqual(summary.errors, []);
  assert.ok(summary.model.gaussians > 0, 'model loaded');
  assert.equal(summary.model.path, 'train/point_cloud.ply');
  const img = await capture(page, VIEW);
  const ref = reference();
  const p = psnr(img, ref);
  console.log(`# agreement: page (.ply) vs mvgsr-render, view ${VIEW} ${img.width}x${img.height}: PSNR ${p.toFixed(2)} dB`);
  assert.ok(coverage(img) > 0.2, 'splat canvas is not blank');
  assert.ok(p >= PLY_MIN_PSNR, `PSNR ${p.toFixed(2)} dB < ${PLY_MIN_PSNR} dB`);
  assert.deepEqual(page.errors, []);
  await page.close();
});

test("viewer: a .ply in another 3DGS tool's layout (reordered, no normals, double xyz, extras) opens and agrees", { timeout: 120000 }, async () => {
  const file = path.join(SHOTS, '..', 'other_tool.ply');
  otherToolPly(path.join(RUN, 'train', 'point_cloud.ply'), file);
  // With the run's scene.json beside it, so the test camera is known.
  const { page, summary } = await openViewer('#open-files', [file, path.join(RUN, 'scene', 'scene.json')]);
  assert.deepEqual(summary.errors, []);
  assert.equal(summary.model.path, 'other_tool.ply');
  const img = await capture(page, VIEW);
  const p = psnr(img, reference());
  console.log(`# agreement: page (other-tool .ply) vs mvgsr-render: PSNR ${p.toFixed(2)} dB`);
  assert.ok(p >= PLY_MIN_PSNR, `PSNR ${p.toFixed(2)} dB < ${PLY_MIN_PSNR} dB`);
  assert.deepEqual(page.errors, []);
  await page.close();
});

test('viewer: view-dependent colour (SH degree 3) agrees with mvgsr-render', { timeout: 120000 }, async () => {
  const { page, summary } = await openViewer('#open-dir', RUN_SH);
  assert.deepEqual(summary.errors, []);
  assert.equal(summary.model.shDegree, 3);
  const ref = reference(RUN_SH);
  const p = psnr(await capture(page, VIEW), ref);
  // Without the SH bands the image must be clearly different, or this test would not test them.
  const p0 = psnr(await capture(page, VIEW, { shDegree: 0 }), ref);
  console.log(`# agreement: page (.ply with SH 1-3) vs mvgsr-render: PSNR ${p.toFixed(2)} dB (SH 0 only: ${p0.toFixed(2)} dB)`);
  assert.ok(p >= PLY_MIN_PSNR, `PSNR ${p.toFixed(2)} dB < ${PLY_MIN_PSNR} dB`);
  assert.ok(p0 < 35, `the SH bands change the image too little (${p0.toFixed(2)} dB)`);
  assert.deepEqual(page.errors, []);
  await page.close();
});

test('report: the compact model keeps SH degree 3 (report of the SH run)', { timeout: 120000 }, async () => {
  const page = await newPage(browser);
  await page.goto(pathToFileURL(path.join(RUN_SH, 'report', 'report.html')).href);
  await page.waitForFunction(() => window.mvgsr && window.mvgsr.app.loaded !== null);
  const s = await page.evaluate(() => window.mvgsr.app.loaded);
  assert.deepEqual(s.errors, []);
  assert.equal(s.model.shDegree, 3);
  const p = psnr(await capture(page, VIEW), reference(RUN_SH));
  console.log(`# agreement: report page (compact model, SH 1-3) vs mvgsr-render: PSNR ${p.toFixed(2)} dB`);
  assert.ok(p >= REPORT_MIN_PSNR, `PSNR ${p.toFixed(2)} dB < ${REPORT_MIN_PSNR} dB`);
  assert.deepEqual(page.errors, []);
  await page.close();
});

test('viewer: a dropped .splat (antimatter15, DC colour only) renders', { timeout: 120000 }, async () => {
  const file = path.join(RUN, '..', 'model.splat');
  const { page, summary } = await openViewer('#open-files', [file, path.join(RUN, 'scene', 'scene.json')]);
  assert.deepEqual(summary.errors, []);
  assert.equal(summary.model.shDegree, 0);
  const img = await capture(page, VIEW);
  const p = psnr(img, reference());
  console.log(`# page (.splat, SH dropped, 8-bit colour and rotation) vs mvgsr-render: PSNR ${p.toFixed(2)} dB`);
  assert.ok(coverage(img) > 0.2, 'splat canvas is not blank');
  assert.ok(p >= 20, `PSNR ${p.toFixed(2)} dB`);
  assert.deepEqual(page.errors, []);
  await page.close();
});

test('report: report.html opens from file:// with splats, mesh, tables, curves and masks', { timeout: 120000 }, async () => {
  const page = await newPage(browser, { width: 1280, height: 900 });
  await page.goto(pathToFileURL(path.join(RUN, 'report', 'report.html')).href);
  await page.waitForFunction(() => window.mvgsr && window.mvgsr.app.loaded !== null);
  const s = await page.evaluate(() => window.mvgsr.app.loaded);
  assert.equal(s.kind, 'report');
  assert.deepEqual(s.errors, []);
  // Splats, from the embedded compact model.
  assert.ok(s.model.gaussians > 0);
  assert.match(s.model.path, /\.mvgs$/);
  const img = await capture(page, VIEW);
  const p = psnr(img, reference());
  console.log(`# agreement: report page (compact model) vs mvgsr-render: PSNR ${p.toFixed(2)} dB`);
  assert.ok(coverage(img) > 0.2, 'splat canvas is not blank');
  assert.ok(p >= REPORT_MIN_PSNR, `PSNR ${p.toFixed(2)} dB < ${REPORT_MIN_PSNR} dB`);
  // Mesh.
  assert.ok(s.mesh && s.mesh.triangles > 0, 'mesh loaded');
  const meshCover = await page.evaluate(() => window.mvgsr.app.mesh.coverage());
  assert.ok(meshCover > 0.05, `mesh covers ${meshCover} of its canvas`);
  // Tables.
  const stages = await page.$$eval('#stage-table tr[data-stage]', (rows) => rows.map((r) => r.dataset.stage));
  for (const st of ['scene', 'train', 'render']) assert.ok(stages.includes(st), `stage ${st} in the table`);
  const views = await page.$$eval('table[data-file="eval/images.json"] tbody tr', (r) => r.length);
  assert.ok(views >= 1, 'per-view metrics');
  const train = await page.$$eval('table[data-file="eval/images_train.json"]', (t) =>
    t.map((e) => ({ caption: e.querySelector('caption').textContent, rows: e.querySelectorAll('tbody tr').length })));
  assert.equal(train.length, 1, 'training-view metrics table');
  assert.match(train[0].caption, /^Training views against the clean photos of /);
  assert.ok(train[0].rows > views, `${train[0].rows} training views`);
  // Curves with data.
  const curves = await page.$$eval('#charts figure', (figs) => Object.fromEntries(
    figs.map((f) => [f.dataset.field, Number(f.querySelector('polyline')?.dataset.count || 0)])));
  for (const field of ['loss', 'psnr', 'gaussians']) assert.ok(curves[field] >= 5, `${field} curve has ${curves[field]} points`);
  // The held-out scores (--eval-every 200 of 600) are their own curve, not train PSNR points.
  assert.equal(curves.heldout_psnr, 3, 'held-out curve: iterations 200, 400, 600');
  // Gallery with masks.
  assert.ok(s.gallery.cards >= 8 && s.gallery.withMasks >= 4, JSON.stringify(s.gallery));
  // Screenshots: the page as it opens (splats in the panel's size) and the curves + gallery.
  await page.evaluate(() => {
    const sv = window.mvgsr.app.splat;
    sv.ui.resolution.value = 'fit';
    sv.ui.sh.value = String(sv.model.shDegree);
    sv.renderNow();
  });
  await page.screenshot({ path: path.join(SHOTS, 'report_top.png') });
  await page.locator('#curves').scrollIntoViewIfNeeded();
  await page.screenshot({ path: path.join(SHOTS, 'report_full.png'), fullPage: true });
  assert.deepEqual(page.errors, []);
  await page.close();
});

test('viewer: a run directory served over http (index.html?run=) loads', { timeout: 120000 }, async () => {
  // Serve dist/ as /app/ and the run as /run/ on loopback. The app probes optional files, so
  // 404s for absent ones are expected here and not counted as errors.
  const roots = { app: path.join(here, '..', 'dist'), run: RUN };
  const server = createServer((req, res) => {
    const [, root, ...rest] = decodeURIComponent(new URL(req.url, 'http://x').pathname).split('/');
    const base = roots[root] && path.resolve(roots[root]);
    const p = base && path.resolve(base, rest.join('/'));
    if (!p || !p.startsWith(base) || !existsSync(p) || !statSync(p).isFile()) {
      res.writeHead(404).end();
      return;
    }
    res.writeHead(200);
    createReadStream(p).pipe(res);
  });
  await new Promise((r) => server.listen(0, '127.0.0.1', r));
  try {
    const port = server.address().port;
    const page = await newPage(browser);
    await page.goto(`http://127.0.0.1:${port}/app/index.html?run=/run/`);
    await page.waitForFunction(() => window.mvgsr.app.loaded !== null);
    const s = await page.evaluate(() => window.mvgsr.app.loaded);
    assert.deepEqual(s.errors, []);
    assert.ok(s.model.gaussians > 0 && s.progressLines > 0 && s.stages.includes('train'));
    const p = psnr(await capture(page, VIEW), reference());
    assert.ok(p >= PLY_MIN_PSNR, `PSNR ${p.toFixed(2)} dB`);
    await page.close();
  } finally {
    server.close();
  }
});
