#!/usr/bin/env python3
"""Test-view PSNR split by how many training views see each pixel.

Usage: covisibility_psnr.py RUN RENDER_DIR [--reference CLEAN_RUN] [--masks DIR] [--figure OUT.png]

RENDER_DIR holds `mvgsr-render --views all` output (<name>_rgb.png, _alpha.png, _depth.tiff) of
one model. For each test view, every pixel with alpha >= 0.5 is lifted to 3D with its rendered
planar depth and projected into every training view; it counts as seen there when it lands inside
the image and the training view's own rendered depth agrees within 1 % (not occluded). PSNR is then
reported over the pixels seen by >= 2 training views, by 1, by none, and over the pixels without
a rendered surface (alpha < 0.5, or no valid planar depth), with each group's share. A diagnosis
tool for held-out-view PSNR: it says whether the error sits where the training photos gave
evidence or where they gave none. The last line gives the mean PSNR over the test views and
what it would be if every pixel seen by >= 2 training views were rendered exactly (the rest
unchanged): how far better fitting alone could lift the score.
--masks DIR (the training masks, <name>.png per training view, nonzero = ignored: e.g.
RUN/scene/masks/distractor_gt or RUN/masks/sam) counts a training view only where its mask
leaves the pixel's projection supervised: the covisibility the masked training had.
--figure writes one row per test view: the photo, the render, the error (mean absolute channel
difference, x4) and the count of training views that see each pixel (black: no surface, red: 0,
orange: 1, green: 2-4, blue: 5 or more).
"""
import argparse
import json
import os

import cv2
import numpy as np


def load_view(render_dir, name):
    rgb = cv2.imread(os.path.join(render_dir, name + "_rgb.png"), cv2.IMREAD_COLOR)[:, :, ::-1]
    alpha = cv2.imread(os.path.join(render_dir, name + "_alpha.png"), cv2.IMREAD_GRAYSCALE)
    depth = cv2.imread(os.path.join(render_dir, name + "_depth.tiff"), cv2.IMREAD_UNCHANGED)
    return rgb.astype(np.float64) / 255.0, alpha.astype(np.float64) / 255.0, depth.astype(np.float64)


def camera(v):
    R = np.array(v["cam_from_world"]["R"]).reshape(3, 3)
    t = np.array(v["cam_from_world"]["t"])
    K = np.array([[v["fx"], 0, v["cx"]], [0, v["fy"], v["cy"]], [0, 0, 1.0]])
    return K, R, t


def psnr(a, b):
    mse = np.mean((a - b) ** 2)
    return float("inf") if mse == 0 else 10 * np.log10(1.0 / mse)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("run")
    ap.add_argument("render_dir")
    ap.add_argument("--reference", help="run dir with the clean photos (default: RUN)")
    ap.add_argument("--masks", help="training masks folder (<name>.png, nonzero = ignored): "
                    "count a view only where its projection is unmasked")
    ap.add_argument("--figure", help="write the per-view picture here (PNG)")
    a = ap.parse_args()
    scene = json.load(open(os.path.join(a.run, "scene", "scene.json")))
    ref = a.reference or a.run
    train = [v for v in scene["views"] if v["split"] == "train"]
    test = [v for v in scene["views"] if v["split"] == "test"]
    def train_mask(v):
        if not a.masks:
            return None
        path = os.path.join(a.masks, v["name"] + ".png")
        m = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
        if m is None:
            raise SystemExit(f"covisibility_psnr: cannot read the mask {path}")
        return m > 0

    train_data = [(camera(v), load_view(a.render_dir, v["name"])[2], train_mask(v)) for v in train]
    groups = {"seen by >= 2": [], "seen by 1": [], "seen by none": [], "no surface": []}
    print("view  " + "  ".join(f"{g} (share, PSNR)" for g in groups))
    rows = []
    per_view = []  # (PSNR, PSNR with the pixels seen by >= 2 training views exact)
    for v in test:
        rgb, alpha, depth = load_view(a.render_dir, v["name"])
        gt = cv2.imread(os.path.join(ref, "scene", "images", v["name"] + ".png"), cv2.IMREAD_COLOR)
        gt = gt[:, :, ::-1].astype(np.float64) / 255.0
        H, W = depth.shape
        K, R, t = camera(v)
        ys, xs = np.mgrid[0:H, 0:W]
        rays = np.stack([(xs + 0.5 - K[0, 2]) / K[0, 0], (ys + 0.5 - K[1, 2]) / K[1, 1], np.ones_like(xs, float)], -1)
        surf = (alpha >= 0.5) & (depth > 0)
        pc = rays * depth[..., None]
        pw = (pc - t) @ R  # world = R^T (x - t)
        count = np.zeros((H, W), int)
        for (Kn, Rn, tn), dn, mn in train_data:
            x = pw @ Rn.T + tn
            z = x[..., 2]
            with np.errstate(divide="ignore", invalid="ignore"):
                u = Kn[0, 0] * x[..., 0] / z + Kn[0, 2]
                w = Kn[1, 1] * x[..., 1] / z + Kn[1, 2]
            ok = surf & (z > 0) & (u >= 0) & (u < dn.shape[1]) & (w >= 0) & (w < dn.shape[0])
            ui = np.clip(np.floor(u).astype(int, copy=False), 0, dn.shape[1] - 1)
            wi = np.clip(np.floor(w).astype(int, copy=False), 0, dn.shape[0] - 1)
            d_there = dn[wi, ui]
            ok &= (d_there > 0) & (np.abs(d_there - z) <= 0.01 * z)
            if mn is not None:
                ok &= ~mn[wi, ui]
            count += ok
        masks = {"seen by >= 2": surf & (count >= 2), "seen by 1": surf & (count == 1),
                 "seen by none": surf & (count == 0), "no surface": ~surf}
        cells = []
        for g, m in masks.items():
            share = m.mean()
            p = psnr(rgb[m], gt[m]) if m.any() else float("nan")
            groups[g].append((m.sum(), np.sum((rgb[m] - gt[m]) ** 2)))
            cells.append(f"{100 * share:5.1f} % {p:6.2f}")
        print(v["name"] + "  " + "   ".join(cells) + f"   all {psnr(rgb, gt):.2f}")
        rest = np.sum((rgb - gt) ** 2) - groups["seen by >= 2"][-1][1]
        per_view.append((psnr(rgb, gt), 10 * np.log10(rgb.size / rest) if rest > 0 else float("inf")))
        if a.figure:
            err = np.clip(4 * np.abs(rgb - gt).mean(-1), 0, 1)
            cov = np.zeros((H, W, 3))
            for lo, hi, colour in [(0, 0, (1, 0, 0)), (1, 1, (1, 0.6, 0)), (2, 4, (0, 0.8, 0)),
                                   (5, 10**9, (0.2, 0.4, 1))]:
                cov[surf & (count >= lo) & (count <= hi)] = colour
            rows.append(np.concatenate([gt, rgb, np.repeat(err[..., None], 3, -1), cov], 1))
    if a.figure and rows:
        fig = (np.concatenate(rows, 0) * 255).round().astype(np.uint8)
        cv2.imwrite(a.figure, fig[:, :, ::-1])
        print(f"figure: {a.figure}")
    print("pooled over the test views:")
    total = sum(n for g in groups.values() for n, _ in g)
    for g, rows in groups.items():
        n = sum(r[0] for r in rows)
        se = sum(r[1] for r in rows)
        p = 10 * np.log10(3 * n / se) if se > 0 else float("inf")
        # the share of the squared error: where the PSNR is lost
        all_se = sum(r[1] for rr in groups.values() for r in rr)
        print(f"  {g:22s} {100 * n / total:5.1f} % of pixels, PSNR {p:6.2f} dB, {100 * se / all_se:5.1f} % of the squared error")
    # What the held-out score could reach from better fitting alone: every pixel that two or more
    # training views see rendered exactly, the rest as it is (a bound for this model's geometry,
    # which decides what counts as seen).
    m = np.mean([p for p, _ in per_view])
    b = np.mean([q for _, q in per_view])
    print(f"mean over the test views: PSNR {m:.2f} dB; with the pixels seen by >= 2 training views "
          f"exact {b:.2f} dB")


if __name__ == "__main__":
    main()
