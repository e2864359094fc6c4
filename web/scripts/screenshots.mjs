// Screenshots of a report for the docs: node scripts/screenshots.mjs <run>/report/report.html OUT_DIR
// Writes web_report.png (splats + mesh panels) and web_report_curves.png (curves + the views with their masks).
import { launch, newPage } from '../test/helpers.mjs';
import { PNG } from 'pngjs';
import { writeFileSync } from 'node:fs';
import path from 'node:path';
import { pathToFileURL } from 'node:url';

const [html, out] = process.argv.slice(2);
const browser = await launch();
const page = await newPage(browser, { width: 1100, height: 700 });
await page.goto(pathToFileURL(path.resolve(html)).href);
await page.waitForFunction(() => window.mvgsr && window.mvgsr.app.loaded !== null);
await page.evaluate(() => window.mvgsr.app.loaded);
await page.evaluate(() => window.mvgsr.app.splat.renderNow());
const shot = async (selectors, name, maxHeight = 1e9) => {
  const boxes = [];
  for (const s of selectors) boxes.push(await page.locator(s).boundingBox());
  const x = Math.min(...boxes.map((b) => b.x)), y = Math.min(...boxes.map((b) => b.y));
  const clip = { x, y, width: Math.max(...boxes.map((b) => b.x + b.width)) - x,
                 height: Math.min(maxHeight, Math.max(...boxes.map((b) => b.y + b.height)) - y) };
  const png = PNG.sync.read(await page.screenshot({ clip, fullPage: true }));
  // Fewer distinct colours compress better: round every channel to a multiple of 8.
  for (let i = 0; i < png.data.length; i++) if ((i & 3) !== 3) png.data[i] = Math.min(255, (png.data[i] + 4) & ~7);
  const file = path.join(out, name);
  writeFileSync(file, PNG.sync.write(png, { colorType: 2, deflateLevel: 9 }));
  console.log(`${file}: ${clip.width}x${clip.height}`);
};
await shot(['#splats', '#mesh'], 'web_report.png');
await shot(['#curves', '#views'], 'web_report_curves.png', 600);
if (page.errors.length) console.error(page.errors.join('\n'));
await browser.close();
