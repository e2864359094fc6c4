#!/usr/bin/env python3
"""Held-out PSNR as the test cameras' principal point is shifted: a registration check.

Usage: principal_point_sweep.py RUN MODEL.ply [--steps=-0.5,-0.25,0,0.25,0.5] [--bin build/bin]

For every (dx, dy) in steps x steps (pixels of the run's image size), all views' cx, cy move by
(dx, dy) in a scratch copy of RUN's scene (the images are linked, not copied) and
`mvgsr-eval images` scores MODEL on the test views. A small shift is close to a small rotation of
each camera, so a held-out view whose score peaks away from (0, 0) is registered off the model
that the training views built (a calibration error, or a convention error such as a half-pixel
principal-point offset); a peak at (0, 0) for every view says the cameras agree with each other
to that step. Prints one line per shift (mean PSNR, mean PSNR inside the object masks, per view)
and, last, each view's best shift.
"""
import argparse
import itertools
import json
import os
import shutil
import subprocess
import tempfile


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run")
    ap.add_argument("model")
    ap.add_argument("--steps", default="-0.5,-0.25,0,0.25,0.5")
    ap.add_argument("--bin", default=os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "build", "bin"))
    ap.add_argument("--threads", default="0")
    a = ap.parse_args()
    steps = [float(s) for s in a.steps.split(",")]
    scene_dir = os.path.join(a.run, "scene")
    base = json.load(open(os.path.join(scene_dir, "scene.json")))
    model = os.path.abspath(a.model)
    best = {}
    with tempfile.TemporaryDirectory(prefix="pp_sweep_") as tmp:
        scratch = os.path.join(tmp, "scene")
        os.makedirs(scratch)
        for entry in os.listdir(scene_dir):
            if entry != "scene.json":
                os.symlink(os.path.abspath(os.path.join(scene_dir, entry)), os.path.join(scratch, entry))
        for dx, dy in itertools.product(steps, steps):
            s = json.loads(json.dumps(base))
            for v in s["views"]:
                v["cx"] += dx
                v["cy"] += dy
            with open(os.path.join(scratch, "scene.json"), "w") as f:
                json.dump(s, f)
            subprocess.run([os.path.join(a.bin, "mvgsr-eval"), "images", tmp, "--model", model, "-j", a.threads],
                           check=True, capture_output=True)
            e = json.load(open(os.path.join(tmp, "eval", "images.json")))
            per_view = []
            for w in e["views"]:
                score = w.get("psnr_object", w["psnr"])
                per_view.append(f"{w['view']} {score:.2f}")
                if w["view"] not in best or score > best[w["view"]][0]:
                    best[w["view"]] = (score, dx, dy)
            obj = f" obj {e['mean_psnr_object']:.3f}" if "mean_psnr_object" in e else ""
            print(f"dx {dx:+.2f} dy {dy:+.2f}  psnr {e['mean_psnr']:.3f}{obj}  " + "  ".join(per_view), flush=True)
        shutil.rmtree(os.path.join(tmp, "eval"), ignore_errors=True)
    print("best shift per view (PSNR inside the object masks where the views have them):")
    for name, (score, dx, dy) in sorted(best.items()):
        print(f"  {name}: {score:.2f} dB at dx {dx:+.2f} dy {dy:+.2f}")


if __name__ == "__main__":
    main()
