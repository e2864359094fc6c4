// The mesh (.glb, written by mvgsr's write_mesh_glb or any glTF exporter) in three.js.
// mvgsr's .glb is y-up: world (x, y, z) was written as (x, −y, −z) (mesh_io.h), so a camera from
// scene.json maps into the glTF frame by the same flip.
import * as THREE from 'three';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';
import { cameraCenter } from './splat_renderer.js';

export class MeshView {
  constructor(canvas) {
    this.canvas = canvas;
    this.renderer = new THREE.WebGLRenderer({ canvas, antialias: true, preserveDrawingBuffer: true });
    this.renderer.setPixelRatio(window.devicePixelRatio || 1);
    // mvgsr's COLOR_0 holds the images' sRGB values as they are (mesh_io.h): show them unchanged
    // instead of letting three.js treat them as linear and brighten them on output.
    this.renderer.outputColorSpace = THREE.LinearSRGBColorSpace;
    this.scene = new THREE.Scene();
    this.background = [0x20, 0x24, 0x2b]; // bytes on the canvas
    this.scene.background = new THREE.Color().setRGB(...this.background.map((v) => v / 255),
                                                     THREE.LinearSRGBColorSpace);
    this.camera = new THREE.PerspectiveCamera(45, 4 / 3, 0.01, 100);
    this.scene.add(new THREE.HemisphereLight(0xffffff, 0x404050, 1.6));
    this.light = new THREE.DirectionalLight(0xffffff, 1.6);
    this.camera.add(this.light);
    this.light.position.set(0.3, 0.5, 1);
    this.scene.add(this.camera);
    this.controls = new OrbitControls(this.camera, canvas);
    this.controls.addEventListener('change', () => this.render());
    this.root = null;
    this.wireframe = false;
    this.stats = null;
    new ResizeObserver(() => this.resize()).observe(canvas);
  }

  resize() {
    const w = this.canvas.clientWidth, h = this.canvas.clientHeight;
    if (!w || !h) return;
    this.renderer.setSize(w, h, false);
    this.camera.aspect = w / h;
    this.camera.updateProjectionMatrix();
    this.render();
  }

  /// Parses .glb bytes and frames the model. Resolves to {vertices, triangles}.
  async load(bytes) {
    const buffer = bytes.buffer.slice(bytes.byteOffset, bytes.byteOffset + bytes.byteLength);
    const gltf = await new Promise((resolve, reject) =>
      new GLTFLoader().parse(buffer, '', resolve, (e) => reject(e instanceof Error ? e : new Error(String(e)))));
    if (this.root) this.scene.remove(this.root);
    this.root = gltf.scene;
    let vertices = 0, triangles = 0;
    this.root.traverse((o) => {
      if (!o.isMesh && !o.isPoints) return;
      const g = o.geometry;
      vertices += g.attributes.position.count;
      triangles += g.index ? g.index.count / 3 : o.isMesh ? g.attributes.position.count / 3 : 0;
      if (o.isMesh && !g.attributes.normal) g.computeVertexNormals();
      const mats = Array.isArray(o.material) ? o.material : [o.material];
      for (const m of mats) {
        m.side = THREE.DoubleSide;
        if (g.attributes.color) m.vertexColors = true;
      }
    });
    this.scene.add(this.root);
    const box = new THREE.Box3().setFromObject(this.root);
    const sphere = box.getBoundingSphere(new THREE.Sphere());
    this.frame(sphere.center, sphere.radius || 1);
    this.stats = { vertices, triangles: Math.round(triangles) };
    this.render();
    return this.stats;
  }

  frame(center, radius) {
    this.controls.target.copy(center);
    const dist = radius / Math.sin((this.camera.fov * Math.PI) / 360);
    this.camera.position.copy(center).add(new THREE.Vector3(0.4, 0.35, 1).normalize().multiplyScalar(dist));
    this.camera.near = dist / 100;
    this.camera.far = dist * 10;
    this.camera.updateProjectionMatrix();
    this.controls.update();
  }

  /// Looks through an mvgsr camera (OpenCV cam_from_world, intrinsics) in the glTF frame.
  setFromMvgsrCamera(cam) {
    const c = cameraCenter(cam);
    const flip = (v) => new THREE.Vector3(v[0], -v[1], -v[2]);
    const R = cam.R;
    const forward = flip([R[6], R[7], R[8]]), down = flip([R[3], R[4], R[5]]);
    this.camera.position.copy(flip(c));
    this.camera.up.copy(down.clone().negate());
    this.camera.fov = (2 * Math.atan(cam.height / (2 * cam.fy)) * 180) / Math.PI;
    const target = flip(c).add(forward.multiplyScalar(Math.max(this.camera.position.length(), 0.5)));
    this.controls.target.copy(target);
    this.camera.lookAt(target);
    this.camera.updateProjectionMatrix();
    this.controls.update();
    this.render();
  }

  setWireframe(on) {
    this.wireframe = on;
    this.root?.traverse((o) => {
      if (o.isMesh) (Array.isArray(o.material) ? o.material : [o.material]).forEach((m) => { m.wireframe = on; });
    });
    this.render();
  }

  render() {
    this.renderer.render(this.scene, this.camera);
  }

  /// Share of canvas pixels that differ from the background (tests: "the mesh renders").
  coverage() {
    this.render();
    const gl = this.renderer.getContext();
    const w = gl.drawingBufferWidth, h = gl.drawingBufferHeight;
    const px = new Uint8Array(w * h * 4);
    gl.readPixels(0, 0, w, h, gl.RGBA, gl.UNSIGNED_BYTE, px);
    const [r, g, b] = this.background;
    let on = 0;
    for (let i = 0; i < px.length; i += 4)
      if (Math.abs(px[i] - r) + Math.abs(px[i + 1] - g) + Math.abs(px[i + 2] - b) > 12) on++;
    return on / (w * h);
  }
}
