// Shared by the browser tests: Debian's Chromium through playwright-core (no browser download),
// WebGL2 on SwiftShader, console-error capture, PNG decoding and PSNR.
import { chromium } from 'playwright-core';
import { PNG } from 'pngjs';
import { readFileSync, existsSync } from 'node:fs';

export const CHROMIUM = process.env.MVGSR_CHROMIUM || '/usr/bin/chromium';

export async function launch() {
  if (!existsSync(CHROMIUM)) throw new Error(`${CHROMIUM} not found (apt-get install chromium)`);
  return chromium.launch({
    executablePath: CHROMIUM,
    args: [
      '--no-sandbox', '--disable-gpu', '--use-angle=swiftshader', '--enable-unsafe-swiftshader',
      '--disable-background-networking', '--disable-component-update', '--disable-sync',
      '--no-first-run', '--disable-quic', '--allow-file-access-from-files',
    ],
  });
}

/// A page that records console errors and uncaught exceptions into `page.errors`.
export async function newPage(browser, { width = 1280, height = 900 } = {}) {
  const page = await browser.newPage({ viewport: { width, height } });
  page.errors = [];
  page.on('console', (m) => {
    if (m.type() === 'error') page.errors.push(`console: ${m.text()}`);
  });
  page.on('pageerror', (e) => page.errors.push(`pageerror: ${e.message}`));
  return page;
}

export function readPng(path) {
  const png = PNG.sync.read(readFileSync(path));
  return { width: png.width, height: png.height, data: png.data }; // RGBA
}

/// PSNR over RGB of two RGBA images of the same size (8-bit, peak 255).
export function psnr(a, b) {
  if (a.width !== b.width || a.height !== b.height)
    throw new Error(`size ${a.width}x${a.height} vs ${b.width}x${b.height}`);
  let se = 0;
  const n = a.width * a.height;
  for (let i = 0; i < n; i++)
    for (let c = 0; c < 3; c++) {
      const d = a.data[4 * i + c] - b.data[4 * i + c];
      se += d * d;
    }
  const mse = se / (3 * n);
  return mse === 0 ? Infinity : 10 * Math.log10((255 * 255) / mse);
}

/// Share of pixels whose RGB differs from `bg` by more than `tol` (sum of abs differences).
export function coverage(img, bg = [0, 0, 0], tol = 12) {
  let on = 0;
  const n = img.width * img.height;
  for (let i = 0; i < n; i++) {
    const d = Math.abs(img.data[4 * i] - bg[0]) + Math.abs(img.data[4 * i + 1] - bg[1]) +
              Math.abs(img.data[4 * i + 2] - bg[2]);
    if (d > tol) on++;
  }
  return on / n;
}

/// Runs the app's capture() in the page and brings the pixels back.
export async function capture(page, view, opts = {}) {
  const r = await page.evaluate(([v, o]) => {
    const px = window.mvgsr.app.splat.capture(v, o);
    let s = '';
    for (let i = 0; i < px.data.length; i += 0x8000) s += String.fromCharCode(...px.data.subarray(i, i + 0x8000));
    return { width: px.width, height: px.height, b64: btoa(s) };
  }, [view, opts]);
  return { width: r.width, height: r.height, data: Buffer.from(r.b64, 'base64') };
}
