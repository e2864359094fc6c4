// Cameras as mvgsr stores them (docs/conventions.md): OpenCV axes (x right, y down, z forward),
// cam_from_world p_cam = R·p_world + t with R row-major, intrinsics in continuous pixel
// coordinates (pixel (0,0) covers [0,1)², centre at 0.5).
import { cameraCenter } from './splat_renderer.js';

const sub = (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
const add = (a, b) => [a[0] + b[0], a[1] + b[1], a[2] + b[2]];
const scale = (a, s) => [a[0] * s, a[1] * s, a[2] * s];
const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
const norm = (a) => Math.hypot(a[0], a[1], a[2]);
const unit = (a) => scale(a, 1 / (norm(a) || 1));

/// cam_from_world of a camera at `eye` looking at `target`, `up` pointing up in the image.
export function lookAt(eye, target, up) {
  const z = unit(sub(target, eye));
  let x = cross(z, up);
  if (norm(x) < 1e-9) x = cross(z, Math.abs(z[0]) < 0.9 ? [1, 0, 0] : [0, 1, 0]);
  x = unit(x);
  const y = cross(z, x); // OpenCV: y points down in the image
  const R = [...x, ...y, ...z];
  return { R, t: [-dot(x, eye), -dot(y, eye), -dot(z, eye)] };
}

/// Cameras of scene.json's views: [{name, split, camera}].
export function sceneCameras(sceneJson) {
  return (sceneJson.views || []).map((v) => ({
    name: v.name,
    split: v.split,
    masks: v.masks || {},
    camera: {
      width: v.width, height: v.height, fx: v.fx, fy: v.fy, cx: v.cx, cy: v.cy,
      R: v.cam_from_world.R.slice(), t: v.cam_from_world.t.slice(),
    },
  }));
}

/// The scene's up direction: minus the mean of the cameras' image-down axes (as mvgsr-render's
/// orbit does), or −y when there are no cameras.
export function sceneUp(cameras) {
  if (!cameras.length) return [0, -1, 0];
  let up = [0, 0, 0];
  for (const c of cameras) up = sub(up, [c.camera.R[3], c.camera.R[4], c.camera.R[5]]);
  return unit(up);
}

/// An interactive camera: intrinsics + pose, orbiting a target point. Rotations keep the roll of
/// the camera it started from, so leaving a training view does not snap the horizon.
export class OrbitCamera {
  constructor(intrinsics, pose, target, up) {
    this.intrinsics = { ...intrinsics };
    this.R = pose.R.slice();
    this.eye = cameraCenter(pose);
    this.target = target.slice();
    this.up = up.slice();
  }

  /// Starts from a scene camera; the target is the point of its optical axis closest to `pivot`.
  static fromCamera(cam, pivot, up) {
    const c = cameraCenter(cam);
    const z = [cam.R[6], cam.R[7], cam.R[8]];
    const along = Math.max(dot(sub(pivot, c), z), 0.05);
    return new OrbitCamera(cam, cam, add(c, scale(z, along)), up);
  }

  /// Frames a sphere (centre, radius) from a side perpendicular to `up`.
  static framing(center, radius, up, width, height) {
    const f = 0.9 * Math.max(width, height);
    const back = unit(cross(up, Math.abs(up[0]) < 0.9 ? [1, 0, 0] : [0, 0, 1]));
    const eye = add(add(center, scale(back, 2.6 * radius)), scale(up, 0.8 * radius));
    const pose = lookAt(eye, center, up);
    return new OrbitCamera({ width, height, fx: f, fy: f, cx: width / 2, cy: height / 2 }, pose,
                           center, up);
  }

  /// The camera for the renderer; `fit` = [w, h] scales the intrinsics to fill that many pixels.
  camera(fit = null) {
    let k = this.intrinsics;
    if (fit) {
      const s = Math.min(fit[0] / k.width, fit[1] / k.height);
      const w = Math.max(1, Math.round(k.width * s)), h = Math.max(1, Math.round(k.height * s));
      k = { width: w, height: h, fx: k.fx * (w / k.width), fy: k.fy * (h / k.height),
            cx: k.cx * (w / k.width), cy: k.cy * (h / k.height) };
    }
    const r = this.R;
    const t = [-(r[0] * this.eye[0] + r[1] * this.eye[1] + r[2] * this.eye[2]),
               -(r[3] * this.eye[0] + r[4] * this.eye[1] + r[5] * this.eye[2]),
               -(r[6] * this.eye[0] + r[7] * this.eye[1] + r[8] * this.eye[2])];
    return { ...k, R: r.slice(), t };
  }

  /// Rotates about the target: `yaw` about the world up, `pitch` about the camera's x axis (rad).
  orbit(yaw, pitch) {
    const rot = (axis, angle) => {
      const [x, y, z] = unit(axis), c = Math.cos(angle), s = Math.sin(angle), C = 1 - c;
      return [x * x * C + c, x * y * C - z * s, x * z * C + y * s,
              y * x * C + z * s, y * y * C + c, y * z * C - x * s,
              z * x * C - y * s, z * y * C + x * s, z * z * C + c];
    };
    const mul = (a, b) => {
      const o = new Array(9).fill(0);
      for (let i = 0; i < 3; i++)
        for (let j = 0; j < 3; j++)
          for (let k = 0; k < 3; k++) o[3 * i + j] += a[3 * i + k] * b[3 * k + j];
      return o;
    };
    const apply = (m, v) => [dot(m.slice(0, 3), v), dot(m.slice(3, 6), v), dot(m.slice(6, 9), v)];
    const xAxis = [this.R[0], this.R[1], this.R[2]];
    const M = mul(rot(xAxis, pitch), rot(this.up, yaw)); // world rotation
    this.eye = add(this.target, apply(M, sub(this.eye, this.target)));
    // world_from_cam' = M · world_from_cam  ⇒  R' = R · Mᵀ
    const Mt = [M[0], M[3], M[6], M[1], M[4], M[7], M[2], M[5], M[8]];
    this.R = mul(this.R, Mt);
  }

  /// Moves towards (factor < 1) or away from the target.
  zoom(factor) {
    this.eye = add(this.target, scale(sub(this.eye, this.target), factor));
  }

  /// Shifts eye and target by (dx, dy) pixels of the current view.
  pan(dx, dy) {
    const d = norm(sub(this.eye, this.target)) / this.intrinsics.fx;
    const move = add(scale([this.R[0], this.R[1], this.R[2]], -dx * d),
                     scale([this.R[3], this.R[4], this.R[5]], -dy * d));
    this.eye = add(this.eye, move);
    this.target = add(this.target, move);
  }
}
