// The mvgsr run viewer: opens a run directory (picked, dropped, served, or embedded by
// mvgsr-report) and shows its splats, mesh, stage timings, metrics, curves and views.
import formats from './formats.json';
import { FileSource, FetchSource, embeddedSource } from './sources.js';
import { parseModel } from './model.js';
import { sceneCameras } from './camera.js';
import { SplatView } from './splat_view.js';
import { parseProgress, trainingCharts } from './charts.js';
import { stageTable, imageMetricsTable, genericMetricsTable } from './tables.js';
import { buildGallery } from './gallery.js';

const $ = (id) => document.getElementById(id);

function note(text) {
  const p = document.createElement('p');
  p.className = 'empty';
  p.textContent = text;
  return p;
}

class App {
  constructor() {
    this.status = $('status');
    this.splat = null;
    this.mesh = null;
    this.meshModule = null;
    this.loaded = null;
    this.summary = {};
    this.errors = [];
    this._bindOpeners();
  }

  setStatus(text, kind = 'info') {
    this.status.textContent = text;
    this.status.className = kind;
  }

  fail(where, err) {
    const msg = `${where}: ${err?.message || err}`;
    this.errors.push(msg);
    console.error(msg);
    return msg;
  }

  _bindOpeners() {
    $('open-dir').addEventListener('change', (e) => {
      if (e.target.files.length) this.open(FileSource.fromFileList(e.target.files));
    });
    $('open-files').addEventListener('change', (e) => {
      if (e.target.files.length) this.open(FileSource.fromFileList(e.target.files));
    });
    document.addEventListener('dragover', (e) => {
      e.preventDefault();
      document.body.classList.add('dragging');
    });
    document.addEventListener('dragleave', () => document.body.classList.remove('dragging'));
    document.addEventListener('drop', async (e) => {
      e.preventDefault();
      document.body.classList.remove('dragging');
      this.open(await FileSource.fromDataTransfer(e.dataTransfer));
    });
    $('show-masks').addEventListener('change', (e) => $('gallery').classList.toggle('no-masks', !e.target.checked));
    $('mesh-wire').addEventListener('change', (e) => this.mesh?.setWireframe(e.target.checked));
    $('mesh-match').addEventListener('click', () => {
      const cam = this.splat?.currentCamera();
      if (cam && this.mesh) this.mesh.setFromMvgsrCamera(cam);
    });
  }

  /// Loads everything a source has; resolves to a summary (also kept in `this.summary`). Opens
  /// run one after another: a run dropped while another still loads waits for it, so the two
  /// never interleave their models, cameras and gallery cards (the later one wins, whole).
  open(source) {
    const previous = this.loaded || Promise.resolve();
    this.loaded = previous.catch(() => {}).then(() => this._open(source));
    return this.loaded;
  }

  async _open(source) {
    this.source = source;
    this.errors = [];
    const s = { run: source.label, kind: source.kind };
    this.summary = s;
    $('run-name').textContent = source.label;
    document.title = `mvgsr · ${source.label}`;
    this.setStatus(`Opening ${source.label} …`);
    const list = source.list();
    const existing = async (paths) => {
      const out = [];
      for (const p of paths) if (await source.has(p)) out.push(p);
      return out;
    };

    // Scene cameras.
    let views = [];
    try {
      // A run's scene/scene.json, or a scene.json dropped beside a model (its cameras).
      const scenePath = (await source.has(formats.run_dir.scene_json)) ? formats.run_dir.scene_json
        : (list || []).find((p) => p === 'scene.json' || p.endsWith('/scene.json'));
      if (scenePath) {
        const scene = JSON.parse(await source.text(scenePath));
        if (scene.layout_version !== formats.run_dir.layout_version)
          this.fail('scene/scene.json', `layout version ${scene.layout_version}, this page reads ${formats.run_dir.layout_version}`);
        views = sceneCameras(scene);
      }
    } catch (e) {
      this.fail('scene/scene.json', e);
    }
    s.views = views.length;

    // Stage manifests and metrics.
    const manifestPaths = list
      ? list.filter((p) => /^[^/]+\/manifest\.json$/.test(p))
      : await existing(formats.run_dir.stages.map((st) => `${st}/${formats.run_dir.manifest}`));
    const manifests = [];
    for (const p of manifestPaths) {
      try {
        manifests.push({ stage: p.split('/')[0], manifest: JSON.parse(await source.text(p)) });
      } catch (e) {
        this.fail(p, e);
      }
    }
    $('stage-table').replaceChildren(manifests.length ? stageTable(manifests) : note('No stage manifests.'));
    s.stages = manifests.map((m) => m.stage);

    const evalPaths = list
      ? list.filter((p) => /^eval\/[^/]+\.json$/.test(p) && !p.endsWith('/manifest.json'))
      : await existing(['eval/images.json', 'eval/images_train.json', 'eval/images_all.json', 'eval/geometry.json']);
    evalPaths.push(...(await existing(formats.run_dir.extra_metrics)));
    const metricEls = [];
    for (const p of evalPaths.sort()) {
      try {
        const j = JSON.parse(await source.text(p));
        metricEls.push(/^eval\/images(_[a-z]+)?\.json$/.test(p) ? imageMetricsTable(j, p) : genericMetricsTable(p, j));
      } catch (e) {
        this.fail(p, e);
      }
    }
    $('metric-tables').replaceChildren(...(metricEls.length ? metricEls : [note('No eval/*.json or masks/metrics.json.')]));
    s.metrics = evalPaths;

    // Curves.
    try {
      const lines = (await source.has(formats.run_dir.progress_jsonl))
        ? parseProgress(await source.text(formats.run_dir.progress_jsonl)) : [];
      const figs = trainingCharts(lines);
      $('charts').replaceChildren(...(lines.length ? figs : [note('No progress.jsonl.')]));
      s.progressLines = lines.length;
    } catch (e) {
      this.fail('progress.jsonl', e);
    }

    // Splats.
    try {
      const modelPath = await this._findModel(source);
      if (!this.splat) {
        this.splat = new SplatView($('splat-canvas'), {
          view: $('splat-view'), sh: $('splat-sh'), background: $('splat-bg'),
          resolution: $('splat-res'), info: $('splat-info'),
        });
      }
      this.splat.setScene(views);
      if (modelPath) {
        this.setStatus(`Reading ${modelPath} …`);
        const model = parseModel(await source.bytes(modelPath), modelPath);
        this.splat.setModel(model, modelPath);
        this.splat.renderNow();
        s.model = { path: modelPath, gaussians: model.count, shDegree: model.shDegree };
      } else {
        $('splat-info').textContent = 'No Gaussian model (train/point_cloud.ply, .splat) in this run.';
      }
    } catch (e) {
      $('splat-info').textContent = this.fail('splats', e);
    }

    // Mesh.
    try {
      const meshPath = await this._findMesh(source);
      if (meshPath) {
        if (!this.mesh) {
          const { MeshView } = await import('./mesh_view.js');
          this.mesh = new MeshView($('mesh-canvas'));
        }
        const stats = await this.mesh.load(await source.bytes(meshPath));
        this.mesh.resize();
        // Start from the splat view's camera: the mesh is in the same (normalised) frame.
        const cam = this.splat?.model ? this.splat.currentCamera() : null;
        if (cam) this.mesh.setFromMvgsrCamera(cam);
        $('mesh-info').textContent = `${meshPath}: ${stats.vertices.toLocaleString('en-US')} vertices, ` +
          `${stats.triangles.toLocaleString('en-US')} triangles`;
        $('mesh').classList.remove('absent');
        s.mesh = { path: meshPath, ...stats };
      } else {
        $('mesh-info').textContent = 'No mesh (mesh/mesh.glb) in this run.';
        $('mesh').classList.add('absent');
      }
    } catch (e) {
      $('mesh-info').textContent = this.fail('mesh', e);
    }

    // Views and masks.
    try {
      const g = await buildGallery($('gallery'), source, views, {
        onPick: (name) => {
          if (!this.splat?.model) return;
          this.splat.setView(name);
          $('splats').scrollIntoView({ behavior: 'smooth' });
        },
      });
      if (!g.cards) $('gallery').replaceChildren(note('No view images (scene/images).'));
      s.gallery = g;
    } catch (e) {
      this.fail('views', e);
    }

    this.setStatus(this.errors.length ? `Opened ${source.label} with ${this.errors.length} problem(s): ${this.errors.join('; ')}`
                                      : `Opened ${source.label}`, this.errors.length ? 'error' : 'ok');
    s.errors = this.errors.slice();
    return s;
  }

  async _findModel(source) {
    if (source.modelPath && (await source.has(source.modelPath))) return source.modelPath;
    for (const p of [formats.run_dir.model, formats.run_dir.latest_model])
      if (await source.has(p)) return p;
    const list = source.list();
    if (!list) return null;
    const re = new RegExp(`\\.(ply|splat|${formats.compact.extension.slice(1)})$`, 'i');
    return list.find((p) => re.test(p) && !p.startsWith('scene/') && !p.includes('checkpoints/') &&
                            !p.startsWith('mesh/')) || null;
  }

  async _findMesh(source) {
    if (await source.has(formats.run_dir.mesh)) return formats.run_dir.mesh;
    const list = source.list();
    return list ? list.find((p) => /\.glb$/i.test(p)) || null : null;
  }
}

function start() {
  const app = new App();
  window.mvgsr = { app, formats, parseModel }; // parseModel: for the tests and the console
  try {
    const embedded = embeddedSource(document);
    if (embedded) {
      document.body.classList.add('report');
      app.open(embedded);
      return;
    }
  } catch (e) {
    app.setStatus(app.fail('report data', e), 'error');
    return;
  }
  const run = new URLSearchParams(location.search).get('run');
  if (run) app.open(new FetchSource(run));
  else app.setStatus('Open a run directory (or drop it, or .ply / .splat / .glb files) to begin.');
}

if (document.readyState === 'loading') document.addEventListener('DOMContentLoaded', start);
else start();
