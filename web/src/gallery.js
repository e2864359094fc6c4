// The views of the scene with their masks drawn over them (255 = masked, docs/conventions.md).
import formats from './formats.json';

/// Mask sets shown over the thumbnails (formats.json, the same list mvgsr-report embeds).
const LOOK = {
  distractor_gt: { label: 'distractor (injected GT)', color: [255, 40, 40] },
  ignore: { label: 'ignore (user)', color: [0, 220, 255] },
  mv: { label: 'Mask_mv (masks stage)', color: [255, 220, 0] },
  sam: { label: 'Mask_sam (masks stage)', color: [255, 0, 255] },
};
export const MASK_SETS = formats.run_dir.gallery_masks.map((m) => ({
  ...m, ...(LOOK[m.key] || { label: m.key, color: [255, 255, 255] }),
}));

function loadImage(url) {
  return new Promise((resolve, reject) => {
    const img = new Image();
    img.onload = () => resolve(img);
    img.onerror = () => reject(new Error(`cannot decode ${url.slice(0, 60)}`));
    img.src = url;
  });
}

/// Draws `img` into `base` and the masks into `overlay`: outline in the set's colour, inside
/// tinted at 40 %. Returns the masked share per set.
function compose(base, overlay, img, masks) {
  const w = img.naturalWidth, h = img.naturalHeight;
  base.width = overlay.width = w;
  base.height = overlay.height = h;
  base.getContext('2d').drawImage(img, 0, 0);
  const octx = overlay.getContext('2d');
  const out = octx.createImageData(w, h);
  const shares = {};
  for (const { set, image } of masks) {
    const scratch = document.createElement('canvas');
    scratch.width = w;
    scratch.height = h;
    const sctx = scratch.getContext('2d');
    sctx.drawImage(image, 0, 0, w, h);
    const m = sctx.getImageData(0, 0, w, h).data;
    const on = (x, y) => x >= 0 && y >= 0 && x < w && y < h && m[4 * (y * w + x)] >= 128;
    let count = 0;
    for (let y = 0; y < h; y++)
      for (let x = 0; x < w; x++) {
        if (!on(x, y)) continue;
        count++;
        const edge = !on(x - 1, y) || !on(x + 1, y) || !on(x, y - 1) || !on(x, y + 1);
        const i = 4 * (y * w + x);
        out.data[i] = set.color[0];
        out.data[i + 1] = set.color[1];
        out.data[i + 2] = set.color[2];
        out.data[i + 3] = Math.max(out.data[i + 3], edge ? 255 : 102);
      }
    shares[set.key] = count / (w * h);
  }
  octx.putImageData(out, 0, 0);
  return shares;
}

/// Builds the gallery into `root`. views: [{name, split, masks}] from scene.json; `onPick(name)`
/// is called when a view is clicked. Returns {cards, withMasks}.
export async function buildGallery(root, source, views, { onPick, showSplit = 'all' } = {}) {
  root.replaceChildren();
  let cards = 0, withMasks = 0;
  for (const v of views) {
    if (showSplit !== 'all' && v.split !== showSplit) continue;
    const imagePath = `${formats.run_dir.images_dir}/${v.name}.png`;
    if (!(await source.has(imagePath))) continue;
    const card = document.createElement('figure');
    card.className = `view ${v.split}`;
    card.dataset.view = v.name;
    const stack = document.createElement('div');
    stack.className = 'stack';
    const base = document.createElement('canvas');
    const overlay = document.createElement('canvas');
    overlay.className = 'overlay';
    stack.append(base, overlay);
    card.appendChild(stack);
    const cap = document.createElement('figcaption');
    card.appendChild(cap);
    root.appendChild(card);
    const img = await loadImage(await source.url(imagePath));
    const masks = [];
    for (const set of MASK_SETS) {
      const p = `${set.dir}/${v.name}.png`;
      if (await source.has(p)) masks.push({ set, image: await loadImage(await source.url(p)) });
    }
    const shares = compose(base, overlay, img, masks);
    const parts = Object.entries(shares).map(([k, s]) => `${k} ${(100 * s).toFixed(1)} %`);
    cap.textContent = `${v.name} · ${v.split}${parts.length ? ` · ${parts.join(', ')}` : ''}`;
    card.dataset.masks = String(masks.length);
    if (masks.length) withMasks++;
    cards++;
    if (onPick) {
      card.title = 'Show the splats from this camera';
      card.addEventListener('click', () => onPick(v.name));
    }
  }
  return { cards, withMasks };
}
