#!/usr/bin/python3
"""Side-by-side error maps of two Mask_sam folders against the GT distractor masks.

White: correct distractor pixels, magenta: false positives, red: missed distractor pixels. Picks the
views where the second folder gains most IoU over the first.

Usage: scripts/mask_compare.py RUN STAGE_A STAGE_B OUT.png [--views 3] [--labels "no veto" "default"]
(e.g. `mvgsr-mask R --no-veto --stage masks_noveto && mvgsr-mask R && scripts/mask_compare.py R
masks_noveto masks docs/dtu_masks_veto.png`). Needs Debian's python3-numpy and python3-opencv.
"""
import argparse
import json
import pathlib
import sys

import cv2
import numpy as np


def read(path, flags):
    img = cv2.imread(str(path), flags)
    if img is None:
        sys.exit(f"{path}: cannot read the image")
    return img


def error_map(s, g):
    out = np.zeros(s.shape + (3,), np.uint8)
    out[s & g] = (255, 255, 255)
    out[s & ~g] = (255, 0, 255)
    out[~s & g] = (0, 0, 255)
    return out


def iou(s, g):
    return (s & g).sum() / max((s | g).sum(), 1)


def label(img, text):
    cv2.putText(img, text, (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 255, 255), 1, cv2.LINE_AA)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=pathlib.Path)
    ap.add_argument("stage_a")
    ap.add_argument("stage_b")
    ap.add_argument("out", type=pathlib.Path)
    ap.add_argument("--views", type=int, default=3)
    ap.add_argument("--labels", nargs=2, default=None)
    a = ap.parse_args()
    labels = a.labels or [a.stage_a, a.stage_b]
    metrics = []
    for st in (a.stage_a, a.stage_b):
        path = a.run / st / "metrics.json"
        if not path.exists():
            sys.exit(f"{path}: missing (run mvgsr-mask --stage {st} first)")
        metrics.append({v["view"]: v for v in json.loads(path.read_text())["views"]})
    gains = []
    for name, va in metrics[0].items():
        vb = metrics[1].get(name)
        if vb and va.get("sam") and vb.get("sam") and va["sam"]["iou"] is not None:
            gains.append((vb["sam"]["iou"] - va["sam"]["iou"], name))
    if not gains:
        sys.exit(f"{a.run}: no view with GT scores in both folders")
    rows = []
    for _, name in sorted(gains)[-a.views:][::-1]:
        photo = read(a.run / "scene" / "images" / f"{name}.png", cv2.IMREAD_COLOR)
        gt = read(a.run / "scene" / "masks" / "distractor_gt" / f"{name}.png", 0) > 127
        row = [photo]
        label(photo, f"view {name}")
        for st, lab in zip((a.stage_a, a.stage_b), labels):
            s = read(a.run / st / "sam" / f"{name}.png", 0) > 127
            e = error_map(s, gt)
            label(e, f"{lab}  IoU {iou(s, gt):.2f}")
            row.append(e)
        rows.append(np.concatenate(row, 1))
    out = np.concatenate(rows, 0)
    out = cv2.resize(out, (out.shape[1] * 2 // 3, out.shape[0] * 2 // 3), interpolation=cv2.INTER_AREA)
    if not cv2.imwrite(str(a.out), out):
        sys.exit(f"{a.out}: cannot write")
    print(f"{a.out}: {out.shape[1]}x{out.shape[0]}")


if __name__ == "__main__":
    main()
