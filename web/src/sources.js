// Where a run's files come from. All three sources answer the same questions with run-relative
// paths ("train/point_cloud.ply"), so the rest of the app does not know which one it reads:
//   FileSource      files picked with <input webkitdirectory> or dropped on the page
//   FetchSource     a run directory on a static server (index.html?run=path/to/run/)
//   EmbeddedSource  the JSON element mvgsr-report writes into report.html
import formats from './formats.json';

export class FileSource {
  /// `files`: Map from run-relative path to File.
  constructor(files, label) {
    this.files = files;
    this.label = label;
    this.kind = 'files';
  }

  /// From a FileList of <input webkitdirectory> (or plain files): strips the picked folder's name.
  static fromFileList(list) {
    const all = [...list];
    const rel = all.map((f) => f.webkitRelativePath || f.name);
    const first = rel[0]?.split('/')[0] ?? '';
    const shared = rel.length > 0 && rel.every((p) => p.includes('/') && p.split('/')[0] === first);
    const files = new Map();
    all.forEach((f, i) => files.set(shared ? rel[i].slice(first.length + 1) : rel[i], f));
    return new FileSource(files, shared ? first : all.map((f) => f.name).join(', '));
  }

  /// From a drop: folders are walked (webkitGetAsEntry), loose files keep their names.
  static async fromDataTransfer(dt) {
    const entries = [...dt.items].map((it) => it.webkitGetAsEntry?.()).filter(Boolean);
    const files = new Map();
    const readAll = (reader) => new Promise((resolve, reject) => {
      const out = [];
      const next = () => reader.readEntries((batch) => {
        if (!batch.length) resolve(out);
        else {
          out.push(...batch);
          next();
        }
      }, reject);
      next();
    });
    const walk = async (entry, prefix) => {
      if (entry.isFile) {
        const file = await new Promise((res, rej) => entry.file(res, rej));
        files.set(prefix + entry.name, file);
      } else if (entry.isDirectory) {
        for (const child of await readAll(entry.createReader())) await walk(child, `${prefix}${entry.name}/`);
      }
    };
    if (entries.length === 1 && entries[0].isDirectory) {
      for (const child of await readAll(entries[0].createReader())) await walk(child, '');
      return new FileSource(files, entries[0].name);
    }
    if (entries.length === 0) {
      for (const f of dt.files) files.set(f.name, f);
    } else {
      for (const e of entries) await walk(e, '');
    }
    return new FileSource(files, [...files.keys()].join(', '));
  }

  list() {
    return [...this.files.keys()];
  }
  async has(path) {
    return this.files.has(path);
  }
  async text(path) {
    return this.files.get(path).text();
  }
  async bytes(path) {
    return new Uint8Array(await this.files.get(path).arrayBuffer());
  }
  async url(path) {
    return URL.createObjectURL(this.files.get(path));
  }
}

export class FetchSource {
  constructor(base) {
    this.base = base.endsWith('/') ? base : `${base}/`;
    this.label = decodeURIComponent(this.base.replace(/\/$/, '').split('/').pop() || this.base);
    this.kind = 'fetch';
    this.cache = new Map();
  }
  list() {
    return null; // a static server need not list folders: callers probe known paths
  }
  async _get(path) {
    if (!this.cache.has(path))
      this.cache.set(path, fetch(this.base + path).then((r) => (r.ok ? r.blob() : null), () => null));
    return this.cache.get(path);
  }
  async has(path) {
    return (await this._get(path)) !== null;
  }
  async text(path) {
    return (await this._get(path)).text();
  }
  async bytes(path) {
    return new Uint8Array(await (await this._get(path)).arrayBuffer());
  }
  async url(path) {
    return this.base + path;
  }
}

function decodeBase64(b64) {
  const bin = atob(b64);
  const out = new Uint8Array(bin.length);
  for (let i = 0; i < bin.length; i++) out[i] = bin.charCodeAt(i);
  return out;
}

export class EmbeddedSource {
  constructor(data) {
    if (data.format !== formats.report.format)
      throw new Error(`embedded data has format '${data.format}', expected '${formats.report.format}'`);
    if (data.version !== formats.report.version)
      throw new Error(`report version ${data.version}; this page reads ${formats.report.version}`);
    this.data = data;
    this.files = data.files || {};
    this.label = data.run_name || 'report';
    this.kind = 'report';
    this.modelPath = data.model_path || null;
  }
  list() {
    return Object.keys(this.files);
  }
  async has(path) {
    return path in this.files;
  }
  async text(path) {
    const f = this.files[path];
    return f.text !== undefined ? f.text : new TextDecoder().decode(decodeBase64(f.base64));
  }
  async bytes(path) {
    const f = this.files[path];
    return f.base64 !== undefined ? decodeBase64(f.base64) : new TextEncoder().encode(f.text);
  }
  async url(path) {
    const f = this.files[path];
    return f.base64 !== undefined ? `data:${f.mime || 'application/octet-stream'};base64,${f.base64}`
                                  : URL.createObjectURL(new Blob([f.text]));
  }
}

/// The report's embedded source, if this page is a report.
export function embeddedSource(doc) {
  const el = doc.getElementById(formats.report.data_element_id);
  if (!el) return null;
  return new EmbeddedSource(JSON.parse(el.textContent));
}
