#!/usr/bin/env python3
"""How many other training views see the distractor pixels that Mask_sam missed.

Usage: missed_covisibility.py RUN RENDER_DIR MASKS_DIR

RUN is a robustified run dir (scene/masks/distractor_gt), RENDER_DIR the `mvgsr-render --views
train` output of the model the masks came from (the coarse model: <name>_rgb.png, _alpha.png,
_depth.tiff), MASKS_DIR an `mvgsr-mask` output folder (sam/<name>.png). A "far" miss is a GT
distractor pixel outside Mask_sam and more than 3 px from it (a region the mask never reached,
as `mvgsr-mask`'s missed_far_px). Each far miss and each clean unmasked pixel with a rendered
surface (alpha >= 0.5) is lifted with the rendered planar depth and projected into every other
training view; it counts as visible there when it lands inside the image and that view's
rendered depth agrees within 1 %. Mask_mv needs two visible neighbours that disagree, so the
pixels seen by fewer than two are out of its reach whatever the features. The script also counts
what a colour vote would flag among the pixels one view sees: the rendered neighbour and the
neighbour's photo both differ (largest channel difference > 0.1 against the nearest of the 3×3
pixels around the projection), for the far misses (caught) and the clean pixels (false
positives).
"""
import json
import os
import sys

import cv2
import numpy as np


def read(path, flag=cv2.IMREAD_COLOR):
    a = cv2.imread(path, flag)
    if a is None:
        raise SystemExit(f"missed_covisibility: cannot read {path}")
    return a


def camera(v):
    R = np.array(v["cam_from_world"]["R"]).reshape(3, 3)
    t = np.array(v["cam_from_world"]["t"])
    K = np.array([[v["fx"], 0, v["cx"]], [0, v["fy"], v["cy"]], [0, 0, 1.0]])
    return K, R, t


def nearest_difference(image, u, w, ref):
    """Smallest largest-channel difference between ref and the 3×3 pixels around (u, w)."""
    H, W = image.shape[:2]
    best = np.full(len(ref), np.inf)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            px = image[np.clip(w + dy, 0, H - 1), np.clip(u + dx, 0, W - 1)]
            best = np.minimum(best, np.abs(px - ref).max(-1))
    return best


def main():
    if len(sys.argv) != 4:
        raise SystemExit(__doc__)
    run, render, masks = sys.argv[1:]
    scene = json.load(open(os.path.join(run, "scene", "scene.json")))
    views = []
    for v in (v for v in scene["views"] if v["split"] == "train"):
        n = v["name"]
        views.append(dict(
            name=n, cam=camera(v),
            photo=read(os.path.join(run, "scene", "images", n + ".png"))[:, :, ::-1] / 255.0,
            rgb=read(os.path.join(render, n + "_rgb.png"))[:, :, ::-1] / 255.0,
            alpha=read(os.path.join(render, n + "_alpha.png"), cv2.IMREAD_GRAYSCALE) / 255.0,
            depth=read(os.path.join(render, n + "_depth.tiff"), cv2.IMREAD_UNCHANGED).astype(np.float64),
            gt=read(os.path.join(run, "scene", "masks", "distractor_gt", n + ".png"), cv2.IMREAD_GRAYSCALE) > 0,
            sam=read(os.path.join(masks, "sam", n + ".png"), cv2.IMREAD_GRAYSCALE) > 0))
    bins = ["0", "1", "2", ">=3"]
    pooled = {"far": np.zeros(4, int), "clean": np.zeros(4, int)}
    vote = {"far": 0, "clean": 0}
    far_off_surface = 0
    print("view    far misses   seen by 0 / 1 / 2 / >=3 other training views")
    for k, d in enumerate(views):
        H, W = d["depth"].shape
        K, R, t = d["cam"]
        surf = (d["alpha"] >= 0.5) & (d["depth"] > 0)
        far = d["gt"] & ~d["sam"] & (cv2.distanceTransform((~d["sam"]).astype(np.uint8), cv2.DIST_L2, 3) > 3)
        far_off_surface += int((far & ~surf).sum())
        sel = surf & (far | (~d["gt"] & ~d["sam"]))
        py, px = np.nonzero(sel)
        rays = np.stack([(px + 0.5 - K[0, 2]) / K[0, 0], (py + 0.5 - K[1, 2]) / K[1, 1], np.ones(len(px))], -1)
        pw = (rays * d["depth"][py, px][:, None] - t) @ R  # world = R^T (x - t)
        ref = d["photo"][py, px]
        seen = np.zeros(len(px), int)
        differs = np.zeros(len(px), int)
        for j, e in enumerate(views):
            if j == k:
                continue
            Kn, Rn, tn = e["cam"]
            x = pw @ Rn.T + tn
            z = x[:, 2]
            with np.errstate(divide="ignore", invalid="ignore"):
                u = np.nan_to_num(Kn[0, 0] * x[:, 0] / z + Kn[0, 2], nan=-1.0, posinf=-1.0, neginf=-1.0)
                w = np.nan_to_num(Kn[1, 1] * x[:, 1] / z + Kn[1, 2], nan=-1.0, posinf=-1.0, neginf=-1.0)
            ok = (z > 0) & (u >= 0) & (u < W) & (w >= 0) & (w < H)
            ui = np.clip(np.floor(u).astype(int), 0, W - 1)
            wi = np.clip(np.floor(w).astype(int), 0, H - 1)
            dn = e["depth"][wi, ui]
            ok &= (dn > 0) & (np.abs(dn - z) <= 0.01 * z)
            seen += ok
            differs += ok & (nearest_difference(e["rgb"], ui, wi, ref) > 0.1) & \
                (nearest_difference(e["photo"], ui, wi, ref) > 0.1)
        is_far = far[py, px]
        for label, m in (("far", is_far), ("clean", ~is_far)):
            pooled[label] += [int((m & (seen == c)).sum()) for c in (0, 1, 2)] + [int((m & (seen >= 3)).sum())]
            vote[label] += int((m & (seen == 1) & (differs == 1)).sum())
        h = [int((is_far & (seen == c)).sum()) for c in (0, 1, 2)] + [int((is_far & (seen >= 3)).sum())]
        if sum(h):
            print(f"{d['name']}  {sum(h):10d}   " + " / ".join(str(x) for x in h))
    print("pooled over the training views (pixels with a rendered surface):")
    for label in ("far", "clean"):
        n = pooled[label].sum()
        print(f"  {label:5s} {n:9d}: " + ", ".join(
            f"seen by {b}: {c} ({100 * c / max(n, 1):.1f} %)" for b, c in zip(bins, pooled[label])))
    print(f"  far misses without a rendered surface: {far_off_surface}")
    print(f"  colour vote where one view sees: catches {vote['far']} far misses, "
          f"flags {vote['clean']} clean pixels")


if __name__ == "__main__":
    main()
