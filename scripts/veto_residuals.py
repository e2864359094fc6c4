#!/usr/bin/python3
"""Residual statistics behind mvgsr-mask's render veto threshold.

For every training view with a GT distractor mask, the largest per-channel |photo - render| of a
render of the coarse model (`mvgsr-render RUN --model-stage coarse --views train --out-stage
render_coarse`), split into GT distractor pixels and the others: the share of each above tau.

Usage: scripts/veto_residuals.py RUN [--render-stage render_coarse] [--tau 0.03 0.05 0.1]
Needs Debian's python3-numpy and python3-opencv (run under /usr/bin/python3).
"""
import argparse
import pathlib
import sys

import cv2
import numpy as np


def load(path, flags=cv2.IMREAD_UNCHANGED):
    img = cv2.imread(str(path), flags)
    if img is None:
        sys.exit(f"{path}: cannot read the image")
    return img


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=pathlib.Path)
    ap.add_argument("--render-stage", default="render_coarse")
    ap.add_argument("--tau", type=float, nargs="+", default=[0.03, 0.05, 0.1, 0.15])
    a = ap.parse_args()
    gt_dir = a.run / "scene" / "masks" / "distractor_gt"
    render_dir = a.run / a.render_stage / "train"
    if not gt_dir.is_dir():
        sys.exit(f"{gt_dir}: no GT distractor masks (a robustified run dir is needed)")
    if not render_dir.is_dir():
        sys.exit(f"{render_dir}: no renders of the training views (mvgsr-render --views train)")
    dist, other = [], []
    for gt_path in sorted(gt_dir.glob("*.png")):
        name = gt_path.stem
        rgb_path = render_dir / f"{name}_rgb.png"
        if not rgb_path.exists():
            continue
        gt = load(gt_path, cv2.IMREAD_GRAYSCALE) > 127
        photo = load(a.run / "scene" / "images" / f"{name}.png", cv2.IMREAD_COLOR)
        render = load(rgb_path, cv2.IMREAD_COLOR)
        if photo.shape != render.shape or gt.shape != photo.shape[:2]:
            sys.exit(f"{rgb_path}: size differs from the photo or the GT mask")
        res = np.abs(photo.astype(np.float32) - render.astype(np.float32)).max(axis=2) / 255
        dist.append(res[gt])
        other.append(res[~gt])
    if not dist:
        sys.exit(f"{render_dir}: no render matches a GT mask")
    dist, other = np.concatenate(dist), np.concatenate(other)
    print(f"{len(dist)} distractor pixels, {len(other)} others")
    print("tau    distractor > tau   others > tau")
    for t in a.tau:
        print(f"{t:<6} {100 * np.mean(dist > t):15.1f} % {100 * np.mean(other > t):12.1f} %")


if __name__ == "__main__":
    main()
