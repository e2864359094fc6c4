// progress.jsonl → training curves as small SVG line charts (no chart library: three series,
// a few hundred points each).

/// Parses progress.jsonl text; malformed or partial lines are skipped (a live run may be writing).
export function parseProgress(text) {
  const out = [];
  for (const line of text.split('\n')) {
    if (!line.trim()) continue;
    try {
      const j = JSON.parse(line);
      if (j && typeof j === 'object') out.push(j);
    } catch {
      // a line being appended
    }
  }
  return out;
}

/// Series of one stage's numeric field against its iteration (or `done`). A resumed run restarts
/// below the last point: the points it recomputes replace the earlier ones. Event lines (those
/// with an `event` key, e.g. mvgsr-train --eval-every's "heldout" scores) form their own series:
/// `event` picks one; without it they are left out.
export function series(lines, stage, field, event = undefined) {
  const pts = [];
  for (const l of lines) {
    if (l.stage !== stage || typeof l[field] !== 'number' || !Number.isFinite(l[field])) continue;
    if (l.event !== event) continue;
    const x = typeof l.iteration === 'number' ? l.iteration : l.done;
    while (pts.length && pts[pts.length - 1][0] >= x) pts.pop();
    pts.push([x, l[field]]);
  }
  return pts;
}

const SVG = 'http://www.w3.org/2000/svg';
function el(name, attrs, parent) {
  const e = document.createElementNS(SVG, name);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v);
  if (parent) parent.appendChild(e);
  return e;
}

function niceTicks(lo, hi, count) {
  const span = hi - lo || Math.abs(hi) || 1;
  const step0 = span / count;
  const mag = 10 ** Math.floor(Math.log10(step0));
  const step = [1, 2, 5, 10].map((m) => m * mag).find((s) => s >= step0);
  const ticks = [];
  for (let v = Math.ceil(lo / step) * step; v <= hi + 1e-9 * span; v += step) ticks.push(v);
  return ticks;
}

function fmt(v) {
  const a = Math.abs(v);
  if (a >= 1e6) return `${(v / 1e6).toFixed(a >= 1e7 ? 0 : 1)}M`;
  if (a >= 1e3) return `${(v / 1e3).toFixed(a >= 1e4 ? 0 : 1)}k`;
  if (a >= 10 || v === 0) return v.toFixed(0);
  if (a >= 1) return v.toFixed(1);
  return v.toPrecision(2);
}

/// An SVG line chart of `points` [[x, y], ...]. Returns the <figure>.
export function lineChart(title, points, { xLabel = 'iteration', unit = '' } = {}) {
  const fig = document.createElement('figure');
  fig.className = 'chart';
  const W = 380, H = 210, L = 48, Rm = 12, T = 12, B = 34;
  const svg = el('svg', { viewBox: `0 0 ${W} ${H}`, role: 'img',
                          'aria-label': title });
  fig.appendChild(svg);
  const cap = document.createElement('figcaption');
  const last = points.length ? points[points.length - 1][1] : null;
  cap.textContent = `${title}${last !== null ? ` — last ${fmt(last)}${unit}` : ' — no data'}`;
  fig.appendChild(cap);
  if (!points.length) return fig;
  const xs = points.map((p) => p[0]), ys = points.map((p) => p[1]);
  let [x0, x1] = [Math.min(...xs), Math.max(...xs)];
  let [y0, y1] = [Math.min(...ys), Math.max(...ys)];
  if (x1 === x0) x1 = x0 + 1;
  if (y1 === y0) [y0, y1] = [y0 - 1, y1 + 1];
  const pad = 0.05 * (y1 - y0);
  y0 -= pad;
  y1 += pad;
  const sx = (x) => L + ((x - x0) / (x1 - x0)) * (W - L - Rm);
  const sy = (y) => T + (1 - (y - y0) / (y1 - y0)) * (H - T - B);
  const axes = el('g', { class: 'axes' }, svg);
  for (const v of niceTicks(y0, y1, 4)) {
    el('line', { x1: L, x2: W - Rm, y1: sy(v), y2: sy(v), class: 'grid' }, axes);
    el('text', { x: L - 6, y: sy(v) + 4, 'text-anchor': 'end' }, axes).textContent = fmt(v);
  }
  for (const v of niceTicks(x0, x1, 5)) {
    el('line', { x1: sx(v), x2: sx(v), y1: H - B, y2: H - B + 4, class: 'tick' }, axes);
    el('text', { x: sx(v), y: H - B + 16, 'text-anchor': 'middle' }, axes).textContent = fmt(v);
  }
  el('text', { x: (L + W - Rm) / 2, y: H - 3, 'text-anchor': 'middle', class: 'label' }, axes)
    .textContent = xLabel;
  el('polyline', {
    class: 'series',
    points: points.map((p) => `${sx(p[0]).toFixed(1)},${sy(p[1]).toFixed(1)}`).join(' '),
    'data-count': points.length,
  }, svg);
  // Hover read-out.
  const dot = el('circle', { r: 3, class: 'hover', visibility: 'hidden' }, svg);
  const tip = el('text', { class: 'tip', visibility: 'hidden' }, svg);
  svg.addEventListener('mousemove', (ev) => {
    const r = svg.getBoundingClientRect();
    const x = x0 + ((((ev.clientX - r.left) * W) / r.width - L) / (W - L - Rm)) * (x1 - x0);
    let best = points[0];
    for (const p of points) if (Math.abs(p[0] - x) < Math.abs(best[0] - x)) best = p;
    dot.setAttribute('cx', sx(best[0]));
    dot.setAttribute('cy', sy(best[1]));
    tip.setAttribute('x', Math.min(sx(best[0]) + 6, W - 110));
    tip.setAttribute('y', Math.max(sy(best[1]) - 6, 12));
    tip.textContent = `${fmt(best[0])}: ${best[1].toPrecision(4)}${unit}`;
    dot.setAttribute('visibility', 'visible');
    tip.setAttribute('visibility', 'visible');
  });
  svg.addEventListener('mouseleave', () => {
    dot.setAttribute('visibility', 'hidden');
    tip.setAttribute('visibility', 'hidden');
  });
  return fig;
}

/// The training charts: loss, PSNR and Gaussian count (plus SSIM when logged, and the held-out
/// PSNR of the test views when the training scored them: mvgsr-train --eval-every).
export function trainingCharts(lines) {
  const specs = [
    ['loss', 'Loss', ''],
    ['psnr', 'Train PSNR', ' dB'],
    ['gaussians', 'Gaussians', ''],
    ['ssim', 'Train SSIM', ''],
  ];
  const figs = [];
  for (const [field, title, unit] of specs) {
    const pts = series(lines, 'train', field);
    if (pts.length || field === 'loss' || field === 'psnr' || field === 'gaussians') {
      const f = lineChart(title, pts, { unit });
      f.dataset.field = field;
      figs.push(f);
    }
  }
  const heldout = series(lines, 'train', 'psnr', 'heldout');
  if (heldout.length) {
    const f = lineChart('Held-out PSNR (test views)', heldout, { unit: ' dB' });
    f.dataset.field = 'heldout_psnr';
    figs.push(f);
  }
  return figs;
}
