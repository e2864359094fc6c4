// Stage manifests and evaluation results as HTML tables.

function h(tag, attrs = {}, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (k === 'class') e.className = v;
    else e.setAttribute(k, v);
  }
  for (const c of children) e.append(c instanceof Node ? c : document.createTextNode(String(c)));
  return e;
}

export function formatValue(v) {
  if (typeof v === 'number') {
    if (Number.isInteger(v)) return v.toLocaleString('en-US');
    const a = Math.abs(v);
    return a !== 0 && (a < 1e-3 || a >= 1e6) ? v.toExponential(3) : v.toPrecision(5).replace(/\.?0+$/, '');
  }
  if (typeof v === 'boolean') return v ? 'yes' : 'no';
  if (v === null || v === undefined) return '—';
  if (typeof v === 'object') return JSON.stringify(v);
  return String(v);
}

function keyValues(obj) {
  const dl = h('dl', { class: 'kv' });
  for (const [k, v] of Object.entries(obj || {})) dl.append(h('dt', {}, k), h('dd', {}, formatValue(v)));
  return dl;
}

/// Order of the pipeline; unknown stages follow alphabetically.
const ORDER = ['scene', 'coarse', 'masks', 'train', 'render', 'mesh', 'eval', 'report'];

/// manifests: [{stage, manifest}] → table of stage, tool, time, finished, summary, options.
export function stageTable(manifests) {
  const rows = [...manifests].sort((a, b) => {
    const ia = ORDER.indexOf(a.stage), ib = ORDER.indexOf(b.stage);
    return (ia < 0 ? 99 : ia) - (ib < 0 ? 99 : ib) || a.stage.localeCompare(b.stage);
  });
  const total = rows.reduce((s, r) => s + (Number(r.manifest.elapsed_s) || 0), 0);
  const table = h('table', { class: 'stages' },
    h('thead', {}, h('tr', {}, ...['stage', 'tool', 'version', 'time (s)', 'finished (UTC)',
                                   'summary', 'options'].map((c) => h('th', {}, c)))));
  const body = h('tbody');
  for (const { stage, manifest: m } of rows) {
    const opts = h('details', {}, h('summary', {}, `${Object.keys(m.options || {}).length} options`),
                   keyValues(m.options));
    body.append(h('tr', { 'data-stage': stage },
      h('td', {}, stage), h('td', {}, m.tool || '—'), h('td', {}, m.version || '—'),
      h('td', { class: 'num' }, typeof m.elapsed_s === 'number' ? m.elapsed_s.toFixed(2) : '—'),
      h('td', {}, m.finished_utc || '—'), h('td', {}, keyValues(m.summary)), h('td', {}, opts)));
  }
  table.append(body);
  table.append(h('tfoot', {}, h('tr', {}, h('td', {}, 'total'), h('td'), h('td'),
                                  h('td', { class: 'num' }, total.toFixed(2)), h('td'), h('td'), h('td'))));
  return table;
}

/// eval/images.json (test views), eval/images_train.json, eval/images_all.json: per-view
/// PSNR/SSIM with the means.
export function imageMetricsTable(j, path = 'eval/images.json') {
  const set = j.views_set === 'train' ? 'Training views' : j.views_set === 'all' ? 'All views' : 'Test views';
  const against = j.reference ? ' against the clean photos of ' + j.reference : '';
  const table = h('table', { class: 'metrics', 'data-file': path },
    h('caption', {}, `${set}${against} (${path})`),
    h('thead', {}, h('tr', {}, h('th', {}, 'view'), h('th', {}, 'PSNR (dB)'), h('th', {}, 'SSIM'))));
  const body = h('tbody');
  for (const v of j.views || [])
    body.append(h('tr', {}, h('td', {}, v.view), h('td', { class: 'num' }, v.psnr.toFixed(2)),
                  h('td', { class: 'num' }, v.ssim.toFixed(4))));
  table.append(body);
  table.append(h('tfoot', {}, h('tr', {}, h('td', {}, 'mean'),
    h('td', { class: 'num' }, (j.mean_psnr ?? NaN).toFixed(2)),
    h('td', { class: 'num' }, (j.mean_ssim ?? NaN).toFixed(4)))));
  return table;
}

/// Any other eval/*.json (geometry.json: Chamfer, F1, ...): its scalar fields.
export function genericMetricsTable(name, j) {
  const table = h('table', { class: 'metrics', 'data-file': name }, h('caption', {}, name));
  const body = h('tbody');
  for (const [k, v] of Object.entries(j))
    if (typeof v !== 'object' || v === null)
      body.append(h('tr', {}, h('th', {}, k), h('td', { class: 'num' }, formatValue(v))));
  table.append(body);
  return table;
}
