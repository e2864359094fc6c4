#!/usr/bin/env python3
"""Where a training's time went, from its progress.jsonl lines.

Usage: train_time_profile.py RUN [--stage train] [--bucket 1000]

Reads the training lines of STAGE in RUN/progress.jsonl (written by mvgsr-train and `mvgsr run`
since the sixteenth session: `window_*` fields, the means per iteration since the line before)
and prints, per bucket of iterations, the Gaussian count at its end, the mean milliseconds per
iteration of the forward, the loss + backward, the update (flattening gradient, statistics, Adam,
densification) and the rest of the loop (held-out scores, snapshots, checkpoints, logging), and
the bucket's seconds; then the totals. A resumed run's lines from before the resume are
repeated after it: only the last line per iteration counts.
"""
import argparse
import json
import os
import sys


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run")
    ap.add_argument("--stage", default="train")
    ap.add_argument("--bucket", type=int, default=1000)
    a = ap.parse_args()
    path = os.path.join(a.run, "progress.jsonl")
    lines = {}
    with open(path) as f:
        for n, text in enumerate(f, 1):
            text = text.strip()
            if not text:
                continue
            try:
                j = json.loads(text)
            except json.JSONDecodeError:
                sys.exit(f"{path}:{n}: not JSON")
            if j.get("stage") != a.stage or "event" in j or "window_iterations" not in j:
                continue
            lines[j["iteration"]] = j  # a resumed run rewrites later iterations: keep the last
    if not lines:
        sys.exit(f"{path}: no training lines with window_* fields for stage {a.stage!r}")
    buckets = {}
    for it in sorted(lines):
        j = lines[it]
        b = buckets.setdefault((it - 1) // a.bucket,
                               {"n": 0, "f": 0, "b": 0, "u": 0, "w": 0, "mr": 0, "mn": 0})
        k = j["window_iterations"]
        b["n"] += k
        b["f"] += k * j["window_forward_ms"]
        b["b"] += k * j["window_backward_ms"]
        b["u"] += k * j["window_update_ms"]
        b["w"] += k * j["window_iteration_ms"]
        # L_mv's neighbour render and NCC (part of loss + backward; lines since the 19th session)
        b["mr"] += k * j.get("window_mv_render_ms", 0)
        b["mn"] += k * j.get("window_mv_ncc_ms", 0)
        b["g"] = j["gaussians"]
        b["last"] = it
    print("| iterations | Gaussians | forward ms | loss + backward ms (of which L_mv render + NCC) "
          "| update ms | rest ms | ms/iteration | seconds |")
    print("|---|---|---|---|---|---|---|---|")
    tot = {"n": 0, "f": 0, "b": 0, "u": 0, "w": 0, "mr": 0, "mn": 0}
    for key in sorted(buckets):
        b = buckets[key]
        n = max(1, b["n"])
        rest = b["w"] - b["f"] - b["b"] - b["u"]
        print(f"| {key * a.bucket + 1}-{b['last']} | {b['g']} | {b['f'] / n:.1f} | {b['b'] / n:.1f} "
              f"({b['mr'] / n:.1f} + {b['mn'] / n:.1f}) | {b['u'] / n:.1f} | {rest / n:.1f} | {b['w'] / n:.1f} | {b['w'] / 1000:.0f} |")
        for k in tot:
            tot[k] += b[k]
    n = max(1, tot["n"])
    rest = tot["w"] - tot["f"] - tot["b"] - tot["u"]
    print(f"| all ({tot['n']}) | | {tot['f'] / n:.1f} | {tot['b'] / n:.1f} "
          f"({tot['mr'] / n:.1f} + {tot['mn'] / n:.1f}) | {tot['u'] / n:.1f} "
          f"| {rest / n:.1f} | {tot['w'] / n:.1f} | {tot['w'] / 1000:.0f} |")
    w = max(1e-9, tot["w"])
    print(f"shares: forward {100 * tot['f'] / w:.1f} %, loss + backward {100 * tot['b'] / w:.1f} %, "
          f"update {100 * tot['u'] / w:.1f} %, rest {100 * rest / w:.1f} %")


if __name__ == "__main__":
    main()
