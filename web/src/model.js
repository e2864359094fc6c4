// Gaussian models in the browser: the standard 3DGS .ply (any tool's property order, ascii or
// binary, any numeric type), antimatter15's .splat and mvgsr-report's compact .mvgs.
// All decode to one GaussianModel in the units the renderer needs:
//   positions Float32Array(3n); scales Float32Array(3n), linear (exp of the PLY's logs);
//   rotations Float32Array(4n), unit quaternions w x y z; opacities Float32Array(n), sigmoid of
//   the PLY's logits; sh Float32Array(n·K·3) in GaussianSet order sh[(i·K + k)·3 + c].
import formats from './formats.json';

const PLY_TYPES = {
  char: ['getInt8', 1], int8: ['getInt8', 1],
  uchar: ['getUint8', 1], uint8: ['getUint8', 1],
  short: ['getInt16', 2], int16: ['getInt16', 2],
  ushort: ['getUint16', 2], uint16: ['getUint16', 2],
  int: ['getInt32', 4], int32: ['getInt32', 4],
  uint: ['getUint32', 4], uint32: ['getUint32', 4],
  float: ['getFloat32', 4], float32: ['getFloat32', 4],
  double: ['getFloat64', 8], float64: ['getFloat64', 8],
};

export function shCoeffCount(degree) {
  return (degree + 1) * (degree + 1);
}

/// Standard 3DGS property names for an SH degree, in file order (formats.json, checked against
/// gaussian_ply_property_names() by tests/tools/report_test.cpp).
export function plyPropertyNames(degree) {
  const g = formats.gaussian_ply;
  const rest = [];
  for (let i = 0; i < 3 * (shCoeffCount(degree) - 1); i++) rest.push(g.rest_prefix + i);
  return [...g.head, ...rest, ...g.tail];
}

function sigmoid(x) {
  return 1 / (1 + Math.exp(-x));
}

function parsePlyHeader(bytes, source) {
  // The header is ASCII up to "end_header\n" (or \r\n).
  const maxHeader = Math.min(bytes.length, 1 << 16);
  let text = '';
  for (let i = 0; i < maxHeader; i++) text += String.fromCharCode(bytes[i]);
  const end = text.indexOf('end_header');
  if (!text.startsWith('ply') || end < 0) throw new Error(`${source}: not a PLY file`);
  let bodyStart = end + 'end_header'.length;
  if (text[bodyStart] === '\r') bodyStart++;
  if (text[bodyStart] !== '\n') throw new Error(`${source}: malformed PLY header end`);
  bodyStart++;
  const lines = text.slice(0, end).split(/\r?\n/);
  let format = null;
  const elements = [];
  for (const raw of lines) {
    const t = raw.trim().split(/\s+/);
    if (t[0] === 'format') format = t[1];
    else if (t[0] === 'element') elements.push({ name: t[1], count: Number(t[2]), props: [] });
    else if (t[0] === 'property') {
      const el = elements[elements.length - 1];
      if (!el) throw new Error(`${source}: property before any element`);
      if (t[1] === 'list') el.props.push({ name: t[4], list: true, countType: t[2], type: t[3] });
      else el.props.push({ name: t[2], list: false, type: t[1] });
    }
  }
  if (!['ascii', 'binary_little_endian', 'binary_big_endian'].includes(format))
    throw new Error(`${source}: unknown PLY format '${format}'`);
  for (const el of elements)
    for (const p of el.props)
      if (!PLY_TYPES[p.type] || (p.list && !PLY_TYPES[p.countType]))
        throw new Error(`${source}: property '${p.name}' has unknown type '${p.type}'`);
  return { format, elements, bodyStart };
}

/// Reads the vertex element into per-property Float64-readable columns: returns {n, get(name)}.
function readPlyVertices(bytes, source) {
  const { format, elements, bodyStart } = parsePlyHeader(bytes, source);
  const vi = elements.findIndex((e) => e.name === 'vertex');
  if (vi < 0) throw new Error(`${source}: no 'vertex' element`);
  const vertex = elements[vi];
  if (vertex.props.some((p) => p.name.startsWith('packed_')))
    throw new Error(`${source}: SuperSplat compressed PLY (packed_*) is not supported; ` +
                    'decompress it in SuperSplat first');
  const n = vertex.count;
  const cols = new Map();
  vertex.props.forEach((p, k) => {
    if (cols.has(p.name)) throw new Error(`${source}: property '${p.name}' appears twice`);
    if (!p.list) cols.set(p.name, { k, data: new Float32Array(n) });
  });
  if (format === 'ascii') {
    const text = new TextDecoder().decode(bytes.subarray(bodyStart));
    const tokens = text.split(/\s+/).filter((s) => s.length > 0);
    let at = 0;
    for (let e = 0; e < vi; e++) {
      for (let r = 0; r < elements[e].count; r++)
        for (const p of elements[e].props) at += p.list ? 1 + Number(tokens[at]) : 1;
    }
    const colByIndex = vertex.props.map((p) => (p.list ? null : cols.get(p.name)));
    for (let i = 0; i < n; i++) {
      for (let k = 0; k < vertex.props.length; k++) {
        if (vertex.props[k].list) {
          at += 1 + Number(tokens[at]);
          continue;
        }
        if (at >= tokens.length) throw new Error(`${source}: truncated ascii vertex data`);
        colByIndex[k].data[i] = Number(tokens[at++]);
      }
    }
  } else {
    const little = format === 'binary_little_endian';
    const view = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
    let at = bodyStart;
    const skipElement = (el) => {
      if (!el.props.some((p) => p.list)) {
        at += el.count * el.props.reduce((s, p) => s + PLY_TYPES[p.type][1], 0);
        return;
      }
      for (let r = 0; r < el.count; r++)
        for (const p of el.props) {
          if (p.list) {
            const [cget, csize] = PLY_TYPES[p.countType];
            const count = view[cget](at, little);
            at += csize + count * PLY_TYPES[p.type][1];
          } else at += PLY_TYPES[p.type][1];
        }
    };
    for (let e = 0; e < vi; e++) skipElement(elements[e]);
    if (vertex.props.some((p) => p.list))
      throw new Error(`${source}: list properties in the vertex element are not supported`);
    const stride = vertex.props.reduce((s, p) => s + PLY_TYPES[p.type][1], 0);
    if (at + stride * n > bytes.length)
      throw new Error(`${source}: expected ${stride * n} bytes of vertex data, file has ` +
                      `${bytes.length - at}`);
    const allFloat = little && vertex.props.every((p) => p.type === 'float' || p.type === 'float32');
    // One aligned copy of the vertex rows lets a Float32Array read the common layout directly.
    const rows = allFloat ? new Float32Array(bytes.slice(at, at + stride * n).buffer) : null;
    let offset = 0;
    for (const p of vertex.props) {
      const [get, size] = PLY_TYPES[p.type];
      const col = cols.get(p.name).data;
      if (rows) {
        const s4 = stride / 4, o4 = offset / 4;
        for (let i = 0; i < n; i++) col[i] = rows[i * s4 + o4];
      } else {
        for (let i = 0, b = at + offset; i < n; i++, b += stride) col[i] = view[get](b, little);
      }
      offset += size;
    }
  }
  return { n, has: (name) => cols.has(name), get: (name) => cols.get(name)?.data };
}

/// Parses a 3DGS .ply from any tool (the property order does not matter; nx ny nz and unknown
/// properties are ignored), like mvgsr's read_gaussian_ply.
export function parseGaussianPly(buffer, source = 'model.ply') {
  const bytes = buffer instanceof Uint8Array ? buffer : new Uint8Array(buffer);
  const v = readPlyVertices(bytes, source);
  const required = ['x', 'y', 'z', 'f_dc_0', 'f_dc_1', 'f_dc_2', ...formats.gaussian_ply.tail];
  for (const name of required)
    if (!v.has(name)) throw new Error(`${source}: missing property '${name}'`);
  let restCount = 0;
  while (v.has(formats.gaussian_ply.rest_prefix + restCount)) restCount++;
  const degree = { 0: 0, 9: 1, 24: 2, 45: 3 }[restCount];
  if (degree === undefined)
    throw new Error(`${source}: ${restCount} f_rest properties (expected 0, 9, 24 or 45)`);
  const n = v.n;
  const K = shCoeffCount(degree);
  const m = allocModel(n, degree);
  const x = v.get('x'), y = v.get('y'), z = v.get('z');
  const s = [0, 1, 2].map((k) => v.get(`scale_${k}`));
  const r = [0, 1, 2, 3].map((k) => v.get(`rot_${k}`));
  const op = v.get('opacity');
  const dc = [0, 1, 2].map((c) => v.get(`f_dc_${c}`));
  const rest = [];
  for (let j = 0; j < restCount; j++) rest.push(v.get(formats.gaussian_ply.rest_prefix + j));
  for (let i = 0; i < n; i++) {
    m.positions[3 * i] = x[i];
    m.positions[3 * i + 1] = y[i];
    m.positions[3 * i + 2] = z[i];
    for (let k = 0; k < 3; k++) m.scales[3 * i + k] = Math.exp(s[k][i]);
    setQuat(m.rotations, i, r[0][i], r[1][i], r[2][i], r[3][i]);
    m.opacities[i] = sigmoid(op[i]);
    for (let c = 0; c < 3; c++) {
      m.sh[i * K * 3 + c] = dc[c][i];
      // f_rest is channel-major: f_rest_{c(K-1) + k-1} = sh[(i*K + k)*3 + c].
      for (let k = 1; k < K; k++) m.sh[(i * K + k) * 3 + c] = rest[c * (K - 1) + k - 1][i];
    }
  }
  return m;
}

/// antimatter15's .splat: 32 bytes per Gaussian (formats.json "splat"); decoded like mvgsr's
/// read_splat (quantised values to the middle of their step).
export function parseSplat(buffer, source = 'model.splat') {
  const bytes = buffer instanceof Uint8Array ? buffer : new Uint8Array(buffer);
  const f = formats.splat;
  if (bytes.length % f.record_bytes !== 0)
    throw new Error(`${source}: size ${bytes.length} is not a multiple of ${f.record_bytes}`);
  const n = bytes.length / f.record_bytes;
  const view = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
  const m = allocModel(n, 0);
  const c0 = formats.gaussian_ply.sh_c0;
  for (let i = 0; i < n; i++) {
    const b = i * f.record_bytes;
    for (let k = 0; k < 3; k++) {
      m.positions[3 * i + k] = view.getFloat32(b + f.position_offset + 4 * k, true);
      m.scales[3 * i + k] = view.getFloat32(b + f.scale_offset + 4 * k, true);
      m.sh[3 * i + k] = ((bytes[b + f.rgba_offset + k] + 0.5) / 255 - 0.5) / c0;
    }
    m.opacities[i] = Math.min((bytes[b + f.rgba_offset + 3] + 0.5) / 255, 0.999);
    const q = (k) => (bytes[b + f.rotation_offset + k] - 128) / 128;
    setQuat(m.rotations, i, q(0), q(1), q(2), q(3));
  }
  return m;
}

function halfToFloat(h) {
  const s = h & 0x8000 ? -1 : 1;
  const e = (h >> 10) & 0x1f;
  const f = h & 0x3ff;
  if (e === 0) return s * f * 2 ** -24;
  if (e === 31) return f ? NaN : s * Infinity;
  return s * (1 + f / 1024) * 2 ** (e - 15);
}

/// mvgsr-report's compact model (layout in libs/tools/include/mvgsr/tools/report.h).
export function parseCompact(buffer, source = 'model.mvgs') {
  const bytes = buffer instanceof Uint8Array ? buffer : new Uint8Array(buffer);
  const c = formats.compact;
  const view = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
  const magic = String.fromCharCode(...bytes.subarray(0, 4));
  if (bytes.length < c.header_bytes || magic !== c.magic)
    throw new Error(`${source}: not a compact Gaussian model`);
  const version = view.getUint32(4, true);
  if (version !== c.version) throw new Error(`${source}: compact model version ${version}`);
  const n = view.getUint32(8, true);
  const degree = view.getUint32(12, true);
  const K = shCoeffCount(degree);
  const rest = 3 * (K - 1);
  let at = c.header_bytes;
  const step = [];
  for (let j = 0; j < rest; j++, at += 4) step.push(view.getFloat32(at, true));
  const align = () => { at = (at + 3) & ~3; };
  const m = allocModel(n, degree);
  for (let i = 0; i < 3 * n; i++, at += 4) m.positions[i] = view.getFloat32(at, true);
  for (let i = 0; i < 3 * n; i++, at += 2) m.scales[i] = Math.exp(halfToFloat(view.getUint16(at, true)));
  align();
  for (let i = 0; i < n; i++) {
    const q = [];
    for (let k = 0; k < 4; k++, at += 2) q.push(halfToFloat(view.getUint16(at, true)));
    setQuat(m.rotations, i, q[0], q[1], q[2], q[3]);
  }
  for (let i = 0; i < n; i++, at += 2) m.opacities[i] = halfToFloat(view.getUint16(at, true));
  align();
  for (let i = 0; i < n; i++)
    for (let k = 0; k < 3; k++, at += 2) m.sh[i * K * 3 + k] = halfToFloat(view.getUint16(at, true));
  align();
  for (let i = 0; i < n; i++)
    for (let j = 0; j < rest; j++, at++) m.sh[(i * K + 1) * 3 + j] = view.getInt8(at) * step[j];
  if (at > bytes.length) throw new Error(`${source}: truncated compact model`);
  return m;
}

/// Dispatches on the file name's extension.
export function parseModel(buffer, name) {
  const lower = name.toLowerCase();
  if (lower.endsWith('.splat')) return parseSplat(buffer, name);
  if (lower.endsWith(formats.compact.extension)) return parseCompact(buffer, name);
  return parseGaussianPly(buffer, name);
}

function allocModel(n, degree) {
  const K = shCoeffCount(degree);
  return {
    count: n,
    shDegree: degree,
    positions: new Float32Array(3 * n),
    scales: new Float32Array(3 * n),
    rotations: new Float32Array(4 * n),
    opacities: new Float32Array(n),
    sh: new Float32Array(n * K * 3),
  };
}

function setQuat(out, i, w, x, y, z) {
  const norm = Math.hypot(w, x, y, z);
  if (!(norm > 0)) {
    out.set([1, 0, 0, 0], 4 * i);
    return;
  }
  out[4 * i] = w / norm;
  out[4 * i + 1] = x / norm;
  out[4 * i + 2] = y / norm;
  out[4 * i + 3] = z / norm;
}

/// Centre and radius that frame the model: per-axis medians and the 90th percentile distance.
export function modelBounds(m) {
  const n = m.count;
  if (n === 0) return { center: [0, 0, 0], radius: 1 };
  const stride = Math.max(1, Math.floor(n / 20000));
  const axis = (k) => {
    const v = [];
    for (let i = 0; i < n; i += stride) v.push(m.positions[3 * i + k]);
    v.sort((a, b) => a - b);
    return v[v.length >> 1];
  };
  const center = [axis(0), axis(1), axis(2)];
  const d = [];
  for (let i = 0; i < n; i += stride)
    d.push(Math.hypot(m.positions[3 * i] - center[0], m.positions[3 * i + 1] - center[1],
                      m.positions[3 * i + 2] - center[2]));
  d.sort((a, b) => a - b);
  return { center, radius: Math.max(d[Math.floor(0.9 * (d.length - 1))], 1e-3) };
}
