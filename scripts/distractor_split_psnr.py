#!/usr/bin/env python3
"""Training-view PSNR of a robustified run against the clean photos, split by the distractors.

Usage: distractor_split_psnr.py RUN RENDER_DIR CLEAN_RUN [--masks DIR]

RUN is a robustified run dir (scene/masks/distractor_gt/ holds the injected distractors),
RENDER_DIR its `mvgsr-render --views train` output (<name>_rgb.png), CLEAN_RUN the run dir it was
robustified from (its scene/images/ are the distractor-free photos), DIR the training masks
(default RUN/masks/sam). Pooled over all training views, the squared error against the clean
photos is reported over all pixels, outside and under the injected distractors, over the
distractor pixels the masks missed, and over the masked pixels: each group's share of the pixels,
its PSNR, and its share of the error. A diagnosis tool: it says whether a masked model loses its
training-view PSNR where the photos gave no evidence (under the distractors), or by learning the
distractors the masks missed.
"""
import argparse
import os

import cv2
import numpy as np


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("run")
    ap.add_argument("render_dir")
    ap.add_argument("clean_run")
    ap.add_argument("--masks", help="training masks (default RUN/masks/sam)")
    a = ap.parse_args()
    gt_dir = os.path.join(a.run, "scene", "masks", "distractor_gt")
    mask_dir = a.masks or os.path.join(a.run, "masks", "sam")
    if not os.path.isdir(gt_dir):
        raise SystemExit(f"{gt_dir}: no injected-distractor masks (not a robustified run?)")
    groups = ("all", "outside the distractors", "under the distractors", "missed by the masks",
              "masked")
    sse = dict.fromkeys(groups, 0.0)
    count = dict.fromkeys(groups, 0)
    names = sorted(os.path.splitext(f)[0] for f in os.listdir(gt_dir) if f.endswith(".png"))
    if not names:
        raise SystemExit(f"{gt_dir}: no masks")

    def read(path, flags):
        img = cv2.imread(path, flags)
        if img is None:
            raise SystemExit(f"{path}: cannot read")
        return img

    for v in names:
        render = read(os.path.join(a.render_dir, v + "_rgb.png"), cv2.IMREAD_COLOR) / 255.0
        clean = read(os.path.join(a.clean_run, "scene", "images", v + ".png"), cv2.IMREAD_COLOR) / 255.0
        gt = read(os.path.join(gt_dir, v + ".png"), cv2.IMREAD_GRAYSCALE) > 127
        mask = read(os.path.join(mask_dir, v + ".png"), cv2.IMREAD_GRAYSCALE) > 127
        if render.shape != clean.shape or gt.shape != render.shape[:2] or mask.shape != gt.shape:
            raise SystemExit(f"view {v}: render, clean photo and masks differ in size")
        err = ((render - clean) ** 2).mean(axis=2)
        for g, sel in zip(groups, (np.ones_like(gt), ~gt, gt, gt & ~mask, mask)):
            sse[g] += float(err[sel].sum())
            count[g] += int(sel.sum())
    print(f"{len(names)} training views against {a.clean_run}/scene/images")
    for g in groups:
        if count[g] == 0:
            print(f"{g:24s} no pixels")
            continue
        p = 10 * np.log10(count[g] / max(sse[g], 1e-30))
        print(f"{g:24s} {100 * count[g] / count['all']:5.1f} % of the pixels  PSNR {p:6.2f} dB"
              f"  {100 * sse[g] / max(sse['all'], 1e-30):5.1f} % of the error")


if __name__ == "__main__":
    main()
