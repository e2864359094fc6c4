// A small WebGL2 sorted-splat renderer that reproduces mvgsr-render's image (3DGS EWA splatting,
// libs/splat/include/mvgsr/splat/rasterizer.h) for a camera given as mvgsr stores it: OpenCV
// cam_from_world (R row-major, t), intrinsics fx fy cx cy in continuous pixel coordinates.
//
// Why not a library: the viewers on npm (gsplat.js, antimatter15's, three.js add-ons) project with
// an OpenGL projection matrix and a symmetric frustum, sort by quantised view distance, blend back
// to front into an 8-bit canvas and drop or approximate view-dependent SH; each of these moves
// pixels away from mvgsr-render. Here the projection uses the intrinsics directly (principal
// point anywhere), Gaussians are sorted exactly by camera z (stable radix sort on the float bits,
// as the CPU rasterizer does), blended front to back into a float target, and the background is
// added through the final transmittance — so the page agrees with mvgsr-render to rounding.
// Residual differences: the CPU stops a pixel once T < 1e-4 (here later Gaussians still add
// T·α·c, at most ~1e-2 of a pixel behind an opaque surface), and float32 GPU maths.
import formats from './formats.json';
import splatVert from './shaders/splat.vert';
import splatFrag from './shaders/splat.frag';
import compositeVert from './shaders/composite.vert';
import compositeFrag from './shaders/composite.frag';

const R = formats.rasterizer;
const WIDTH_LOG2 = 12; // data textures are 4096 texels wide

function stripComments(src) {
  // GLSL ES sources must be ASCII; the comments carry the maths in Unicode.
  return src.replace(/\/\/.*$/gm, '');
}

function compile(gl, type, src, name) {
  const s = gl.createShader(type);
  gl.shaderSource(s, stripComments(src));
  gl.compileShader(s);
  if (!gl.getShaderParameter(s, gl.COMPILE_STATUS))
    throw new Error(`${name}: ${gl.getShaderInfoLog(s)}`);
  return s;
}

function link(gl, vs, fs, name) {
  const p = gl.createProgram();
  gl.attachShader(p, compile(gl, gl.VERTEX_SHADER, vs, `${name}.vert`));
  gl.attachShader(p, compile(gl, gl.FRAGMENT_SHADER, fs, `${name}.frag`));
  gl.linkProgram(p);
  if (!gl.getProgramParameter(p, gl.LINK_STATUS)) throw new Error(`${name}: ${gl.getProgramInfoLog(p)}`);
  const uniforms = {};
  const n = gl.getProgramParameter(p, gl.ACTIVE_UNIFORMS);
  for (let i = 0; i < n; i++) {
    const info = gl.getActiveUniform(p, i);
    uniforms[info.name.replace(/\[0\]$/, '')] = gl.getUniformLocation(p, info.name);
  }
  return { program: p, uniforms };
}

/// Camera centre in world coordinates: −Rᵀ t.
export function cameraCenter(cam) {
  const r = cam.R, t = cam.t;
  return [
    -(r[0] * t[0] + r[3] * t[1] + r[6] * t[2]),
    -(r[1] * t[0] + r[4] * t[1] + r[7] * t[2]),
    -(r[2] * t[0] + r[5] * t[1] + r[8] * t[2]),
  ];
}

/// Stable LSD radix sort of `vals` by 32-bit `keys`, 3 passes of 11 bits (the CPU rasterizer's
/// sort). Returns the sorted values (one of the two buffers).
function radixSort(keys, vals, n, tmpKeys, tmpVals) {
  const hist = new Uint32Array(2048);
  let k = keys, v = vals, k2 = tmpKeys, v2 = tmpVals;
  for (let shift = 0; shift < 33; shift += 11) {
    hist.fill(0);
    for (let i = 0; i < n; i++) hist[(k[i] >>> shift) & 2047]++;
    let sum = 0;
    for (let d = 0; d < 2048; d++) {
      const c = hist[d];
      hist[d] = sum;
      sum += c;
    }
    for (let i = 0; i < n; i++) {
      const pos = hist[(k[i] >>> shift) & 2047]++;
      k2[pos] = k[i];
      v2[pos] = v[i];
    }
    [k, k2] = [k2, k];
    [v, v2] = [v2, v];
  }
  return v;
}

export class SplatRenderer {
  constructor(canvas) {
    this.canvas = canvas;
    const gl = canvas.getContext('webgl2', {
      antialias: false,
      alpha: false,
      depth: false,
      stencil: false,
      premultipliedAlpha: false,
      preserveDrawingBuffer: true,
    });
    if (!gl) throw new Error('WebGL2 is not available in this browser');
    this.gl = gl;
    this.maxTexture = gl.getParameter(gl.MAX_TEXTURE_SIZE);
    // Accumulation precision: float32 where it can be blended, else half, else 8 bit.
    const cbf = gl.getExtension('EXT_color_buffer_float');
    const fblend = gl.getExtension('EXT_float_blend');
    const cbh = gl.getExtension('EXT_color_buffer_half_float');
    if (cbf && fblend) this.accumFormat = { internal: gl.RGBA32F, type: gl.FLOAT, name: 'float32' };
    else if (cbf || cbh) this.accumFormat = { internal: gl.RGBA16F, type: gl.HALF_FLOAT, name: 'float16' };
    else this.accumFormat = { internal: gl.RGBA8, type: gl.UNSIGNED_BYTE, name: 'unorm8' };
    this.splat = link(gl, splatVert, splatFrag, 'splat');
    this.composite = link(gl, compositeVert, compositeFrag, 'composite');

    this.vao = gl.createVertexArray();
    gl.bindVertexArray(this.vao);
    const quad = gl.createBuffer();
    gl.bindBuffer(gl.ARRAY_BUFFER, quad);
    gl.bufferData(gl.ARRAY_BUFFER, new Float32Array([-1, -1, 1, -1, -1, 1, 1, 1]), gl.STATIC_DRAW);
    const aCorner = gl.getAttribLocation(this.splat.program, 'a_corner');
    gl.enableVertexAttribArray(aCorner);
    gl.vertexAttribPointer(aCorner, 2, gl.FLOAT, false, 0, 0);
    this.indexBuffer = gl.createBuffer();
    gl.bindBuffer(gl.ARRAY_BUFFER, this.indexBuffer);
    const aIndex = gl.getAttribLocation(this.splat.program, 'a_index');
    gl.enableVertexAttribArray(aIndex);
    gl.vertexAttribIPointer(aIndex, 1, gl.UNSIGNED_INT, 0, 0);
    gl.vertexAttribDivisor(aIndex, 1);
    gl.bindVertexArray(null);
    this.emptyVao = gl.createVertexArray();
    this.model = null;
    this.textures = [];
    this.fbo = null;
    this.fboSize = [0, 0];
  }

  /// Uploads a GaussianModel (model.js). Covariances Σ = R S² Rᵀ are computed here once.
  setModel(model) {
    const gl = this.gl;
    for (const t of this.textures) gl.deleteTexture(t);
    this.textures = [];
    const n = model.count;
    const width = 1 << WIDTH_LOG2;
    // The SH texture must fit: drop bands of a model too large for this GPU's texture size.
    let degree = model.shDegree;
    const texelsFor = (d) => Math.ceil(((d + 1) * (d + 1) * 3) / 4);
    while (degree > 0 && Math.ceil((n * texelsFor(degree)) / width) > this.maxTexture) degree--;
    if (Math.ceil((n * texelsFor(degree)) / width) > this.maxTexture)
      throw new Error(`${n} Gaussians do not fit into this GPU's ${this.maxTexture}² textures`);
    const shTexels = texelsFor(degree);
    const rows = Math.max(1, Math.ceil(n / width));
    const center = new Float32Array(width * rows * 4);
    const covA = new Float32Array(width * rows * 4);
    const covB = new Float32Array(width * rows * 4);
    for (let i = 0; i < n; i++) {
      center[4 * i] = model.positions[3 * i];
      center[4 * i + 1] = model.positions[3 * i + 1];
      center[4 * i + 2] = model.positions[3 * i + 2];
      center[4 * i + 3] = model.opacities[i];
      const w = model.rotations[4 * i], x = model.rotations[4 * i + 1];
      const y = model.rotations[4 * i + 2], z = model.rotations[4 * i + 3];
      const m = [
        1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
        2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
        2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
      ];
      const s0 = model.scales[3 * i] ** 2, s1 = model.scales[3 * i + 1] ** 2;
      const s2 = model.scales[3 * i + 2] ** 2;
      const cov = (r, c) => m[3 * r] * m[3 * c] * s0 + m[3 * r + 1] * m[3 * c + 1] * s1 +
                            m[3 * r + 2] * m[3 * c + 2] * s2;
      covA[4 * i] = cov(0, 0);
      covA[4 * i + 1] = cov(0, 1);
      covA[4 * i + 2] = cov(0, 2);
      covA[4 * i + 3] = cov(1, 1);
      covB[4 * i] = cov(1, 2);
      covB[4 * i + 1] = cov(2, 2);
    }
    const K = (model.shDegree + 1) ** 2, Kt = (degree + 1) ** 2;
    const shRows = Math.max(1, Math.ceil((n * shTexels) / width));
    const sh = new Float32Array(width * shRows * 4);
    for (let i = 0; i < n; i++) {
      const base = i * shTexels * 4;
      sh.set(model.sh.subarray(i * K * 3, i * K * 3 + Kt * 3), base);
    }
    this.textures = [
      this._dataTexture(center, width, rows),
      this._dataTexture(covA, width, rows),
      this._dataTexture(covB, width, rows),
      this._dataTexture(sh, width, shRows),
    ];
    this.model = model;
    this.textureShDegree = degree;
    this.shTexels = shTexels;
    this.depthKeys = new Uint32Array(n);
    this.depthFloats = new Float32Array(this.depthKeys.buffer);
    this.order = new Uint32Array(n);
    this.tmpKeys = new Uint32Array(n);
    this.tmpOrder = new Uint32Array(n);
  }

  _dataTexture(data, width, height) {
    const gl = this.gl;
    const t = gl.createTexture();
    gl.bindTexture(gl.TEXTURE_2D, t);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MIN_FILTER, gl.NEAREST);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MAG_FILTER, gl.NEAREST);
    gl.texImage2D(gl.TEXTURE_2D, 0, gl.RGBA32F, width, height, 0, gl.RGBA, gl.FLOAT, data);
    return t;
  }

  _ensureTarget(w, h) {
    const gl = this.gl;
    if (this.fbo && this.fboSize[0] === w && this.fboSize[1] === h) return;
    if (this.fbo) {
      gl.deleteFramebuffer(this.fbo);
      gl.deleteTexture(this.accum);
    }
    this.accum = gl.createTexture();
    gl.bindTexture(gl.TEXTURE_2D, this.accum);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MIN_FILTER, gl.NEAREST);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MAG_FILTER, gl.NEAREST);
    gl.texImage2D(gl.TEXTURE_2D, 0, this.accumFormat.internal, w, h, 0, gl.RGBA,
                  this.accumFormat.type, null);
    this.fbo = gl.createFramebuffer();
    gl.bindFramebuffer(gl.FRAMEBUFFER, this.fbo);
    gl.framebufferTexture2D(gl.FRAMEBUFFER, gl.COLOR_ATTACHMENT0, gl.TEXTURE_2D, this.accum, 0);
    if (gl.checkFramebufferStatus(gl.FRAMEBUFFER) !== gl.FRAMEBUFFER_COMPLETE)
      throw new Error(`the ${this.accumFormat.name} accumulation target is not renderable`);
    this.fboSize = [w, h];
  }

  /// Sorts the Gaussians in front of the near plane by camera z; returns how many.
  _sort(cam) {
    const m = this.model, n = m.count, p = m.positions;
    const [r6, r7, r8] = [cam.R[6], cam.R[7], cam.R[8]];
    const near = R.near_plane;
    let count = 0;
    for (let i = 0; i < n; i++) {
      const z = r6 * p[3 * i] + r7 * p[3 * i + 1] + r8 * p[3 * i + 2] + cam.t[2];
      if (z > near) {
        this.depthFloats[count] = z; // positive floats sort like their bit patterns
        this.tmpOrder[count] = i;
        count++;
      }
    }
    // Keys/values must live in separate buffers from the scratch copies.
    const sorted = radixSort(this.depthKeys, this.tmpOrder, count, this.tmpKeys, this.order);
    if (sorted !== this.order) this.order.set(sorted.subarray(0, count));
    return count;
  }

  /// Renders `cam` ({width, height, fx, fy, cx, cy, R[9], t[3]}) into the canvas, whose drawing
  /// buffer is set to width × height. Options: background [r, g, b] 0..1, shDegree (−1: all).
  render(cam, { background = [0, 0, 0], shDegree = -1 } = {}) {
    const gl = this.gl;
    const t0 = performance.now();
    const W = cam.width, H = cam.height;
    if (this.canvas.width !== W) this.canvas.width = W;
    if (this.canvas.height !== H) this.canvas.height = H;
    this._ensureTarget(W, H);
    gl.bindFramebuffer(gl.FRAMEBUFFER, this.fbo);
    gl.viewport(0, 0, W, H);
    gl.clearColor(0, 0, 0, 0);
    gl.clear(gl.COLOR_BUFFER_BIT);
    let visible = 0;
    if (this.model && this.model.count > 0) {
      visible = this._sort(cam);
      const degree = shDegree < 0 ? this.textureShDegree : Math.min(shDegree, this.textureShDegree);
      gl.bindBuffer(gl.ARRAY_BUFFER, this.indexBuffer);
      gl.bufferData(gl.ARRAY_BUFFER, this.order.subarray(0, visible), gl.DYNAMIC_DRAW);
      const { program, uniforms: u } = this.splat;
      gl.useProgram(program);
      this.textures.forEach((tex, k) => {
        gl.activeTexture(gl.TEXTURE0 + k);
        gl.bindTexture(gl.TEXTURE_2D, tex);
      });
      gl.uniform1i(u.u_center, 0);
      gl.uniform1i(u.u_cov_a, 1);
      gl.uniform1i(u.u_cov_b, 2);
      gl.uniform1i(u.u_sh, 3);
      gl.uniform1i(u.u_width_log2, WIDTH_LOG2);
      gl.uniform1i(u.u_sh_texels, this.shTexels);
      gl.uniform1i(u.u_sh_degree, degree);
      gl.uniform3f(u.u_r0, cam.R[0], cam.R[1], cam.R[2]);
      gl.uniform3f(u.u_r1, cam.R[3], cam.R[4], cam.R[5]);
      gl.uniform3f(u.u_r2, cam.R[6], cam.R[7], cam.R[8]);
      gl.uniform3f(u.u_t, cam.t[0], cam.t[1], cam.t[2]);
      gl.uniform3fv(u.u_cam_center, cameraCenter(cam));
      gl.uniform4f(u.u_K, cam.fx, cam.fy, cam.cx, cam.cy);
      gl.uniform2f(u.u_size, W, H);
      const m = R.frustum_margin;
      gl.uniform4f(u.u_lim, (cam.cx + m * W) / cam.fx, (W - cam.cx + m * W) / cam.fx,
                   (cam.cy + m * H) / cam.fy, (H - cam.cy + m * H) / cam.fy);
      gl.uniform1f(u.u_near, R.near_plane);
      gl.uniform1f(u.u_dilation, R.dilation);
      gl.uniform1f(u.u_cutoff, R.sigma_cutoff);
      gl.uniform1f(u.u_height, H);
      gl.uniform1f(u.u_max_alpha, R.max_alpha);
      gl.uniform1f(u.u_min_alpha, R.min_alpha);
      gl.uniform1f(u.u_min_power, -0.5 * R.sigma_cutoff * R.sigma_cutoff);
      gl.enable(gl.BLEND);
      gl.blendEquation(gl.FUNC_ADD);
      gl.blendFuncSeparate(gl.ONE_MINUS_DST_ALPHA, gl.ONE, gl.ONE_MINUS_DST_ALPHA, gl.ONE);
      gl.bindVertexArray(this.vao);
      gl.drawArraysInstanced(gl.TRIANGLE_STRIP, 0, 4, visible);
      gl.bindVertexArray(null);
      gl.disable(gl.BLEND);
    }
    gl.bindFramebuffer(gl.FRAMEBUFFER, null);
    gl.viewport(0, 0, W, H);
    const { program, uniforms: u } = this.composite;
    gl.useProgram(program);
    gl.activeTexture(gl.TEXTURE0);
    gl.bindTexture(gl.TEXTURE_2D, this.accum);
    gl.uniform1i(u.u_accum, 0);
    gl.uniform3f(u.u_background, background[0], background[1], background[2]);
    gl.bindVertexArray(this.emptyVao);
    gl.drawArrays(gl.TRIANGLES, 0, 3);
    gl.bindVertexArray(null);
    return { visible, ms: performance.now() - t0, accumulation: this.accumFormat.name };
  }

  /// The canvas's pixels as RGBA bytes, top row first (as the PNGs mvgsr-render writes).
  readPixels() {
    const gl = this.gl;
    const W = this.canvas.width, H = this.canvas.height;
    const raw = new Uint8Array(W * H * 4);
    gl.bindFramebuffer(gl.FRAMEBUFFER, null);
    gl.readPixels(0, 0, W, H, gl.RGBA, gl.UNSIGNED_BYTE, raw);
    const out = new Uint8Array(W * H * 4);
    for (let y = 0; y < H; y++) out.set(raw.subarray((H - 1 - y) * W * 4, (H - y) * W * 4), y * W * 4);
    return { width: W, height: H, data: out };
  }
}
