// The interactive splat view: SplatRenderer + an orbit camera + the controls beside the canvas.
import { SplatRenderer } from './splat_renderer.js';
import { OrbitCamera, sceneUp } from './camera.js';
import { modelBounds } from './model.js';

const BACKGROUNDS = { black: [0, 0, 0], white: [1, 1, 1], grey: [0.5, 0.5, 0.5] };

export class SplatView {
  /// ui: {view, sh, background, resolution (select elements), info (element)}
  constructor(canvas, ui) {
    this.canvas = canvas;
    this.ui = ui;
    this.renderer = new SplatRenderer(canvas);
    this.cameras = [];
    this.up = [0, -1, 0];
    this.pivot = [0, 0, 0];
    this.orbit = null;
    this.model = null;
    this.pending = false;
    this.last = null;
    this._bindControls();
  }

  /// Scene cameras from scene.json (camera.js sceneCameras); the orbit pivots about the origin of
  /// the normalised frame, where mvgsr puts the object.
  setScene(cameras) {
    this.cameras = cameras;
    this.orbit = null; // a new run starts from its own cameras
    this.up = sceneUp(cameras);
    this.pivot = [0, 0, 0];
    const sel = this.ui.view;
    sel.replaceChildren(new Option('free orbit', ''));
    for (const c of cameras) sel.append(new Option(`${c.name} (${c.split})`, c.name));
  }

  setModel(model, name) {
    this.renderer.setModel(model);
    this.model = model;
    this.modelName = name;
    const sh = this.ui.sh;
    sh.replaceChildren();
    for (let d = model.shDegree; d >= 0; d--) sh.append(new Option(`SH degree ${d}`, String(d)));
    if (!this.cameras.length) {
      const b = modelBounds(model);
      this.pivot = b.center;
      this.orbit = OrbitCamera.framing(b.center, b.radius, this.up, 800, 600);
    } else if (!this.orbit) {
      const first = this.cameras.find((c) => c.split === 'test') || this.cameras[0];
      this.setView(first.name, false);
    }
    this.schedule();
  }

  /// Looks through a scene camera by name (exactly its intrinsics and pose).
  setView(name, render = true) {
    const c = this.cameras.find((v) => v.name === name);
    if (!c) throw new Error(`no view '${name}' in scene.json`);
    this.orbit = OrbitCamera.fromCamera(c.camera, this.pivot, this.up);
    this.ui.view.value = name;
    if (render) this.schedule();
  }

  currentCamera() {
    if (!this.orbit) return null;
    const fit = this.ui.resolution.value === 'fit';
    if (!fit) return this.orbit.camera();
    const dpr = window.devicePixelRatio || 1;
    const box = this.canvas.parentElement.getBoundingClientRect();
    const w = Math.max(64, Math.round(box.width * dpr));
    const h = Math.max(64, Math.round(Math.min(box.width * 0.75, window.innerHeight * 0.7) * dpr));
    return this.orbit.camera([w, h]);
  }

  renderNow() {
    const cam = this.currentCamera();
    if (!cam || !this.model) return null;
    this.last = this.renderer.render(cam, {
      background: BACKGROUNDS[this.ui.background.value] || [0, 0, 0],
      shDegree: this.ui.sh.value === '' ? -1 : Number(this.ui.sh.value),
    });
    this.ui.info.textContent =
      `${this.modelName}: ${this.model.count.toLocaleString('en-US')} Gaussians, SH degree ` +
      `${this.model.shDegree} · ${cam.width}×${cam.height} px · ${this.last.visible.toLocaleString('en-US')} ` +
      `in front · sort + draw ${this.last.ms.toFixed(0)} ms · ${this.last.accumulation} blending`;
    return this.last;
  }

  schedule() {
    if (this.pending) return;
    this.pending = true;
    requestAnimationFrame(() => {
      this.pending = false;
      this.renderNow();
    });
  }

  /// Renders a scene view at its own resolution and returns the canvas pixels (tests, agreement
  /// with mvgsr-render). background: 'black' | 'white' | 'grey'.
  capture(name, { background = 'black', shDegree = -1 } = {}) {
    this.setView(name, false);
    this.ui.resolution.value = 'native';
    this.ui.background.value = background;
    if (shDegree >= 0) this.ui.sh.value = String(shDegree);
    else this.ui.sh.value = String(this.model.shDegree);
    this.renderNow();
    return this.renderer.readPixels();
  }

  _bindControls() {
    for (const k of ['sh', 'background', 'resolution']) this.ui[k].addEventListener('change', () => this.schedule());
    this.ui.view.addEventListener('change', () => {
      if (this.ui.view.value) this.setView(this.ui.view.value);
    });
    window.addEventListener('resize', () => this.schedule());
    let drag = null;
    this.canvas.addEventListener('contextmenu', (e) => e.preventDefault());
    this.canvas.addEventListener('pointerdown', (e) => {
      drag = { x: e.clientX, y: e.clientY, pan: e.button !== 0 || e.shiftKey };
      this.canvas.setPointerCapture(e.pointerId);
    });
    this.canvas.addEventListener('pointermove', (e) => {
      if (!drag || !this.orbit) return;
      const dx = e.clientX - drag.x, dy = e.clientY - drag.y;
      drag.x = e.clientX;
      drag.y = e.clientY;
      const rect = this.canvas.getBoundingClientRect();
      const toPixels = this.orbit.intrinsics.width / Math.max(rect.width, 1);
      if (drag.pan) this.orbit.pan(dx * toPixels, dy * toPixels);
      else this.orbit.orbit(-dx * 0.006, dy * 0.006);
      this.ui.view.value = '';
      this.schedule();
    });
    this.canvas.addEventListener('pointerup', () => { drag = null; });
    this.canvas.addEventListener('wheel', (e) => {
      if (!this.orbit) return;
      e.preventDefault();
      this.orbit.zoom(Math.exp(e.deltaY * 0.001));
      this.ui.view.value = '';
      this.schedule();
    }, { passive: false });
  }
}
