#!/usr/bin/env python3
"""Learning with two builds side by side: do their curves agree in distribution?

For a change that alters the order of float sums (so the golden runs change bit for bit), train one config with
both binaries for several seeds, two runs at a time with one thread each, and print per seed and binary the
mean training return over the whole phase (the area under the curve), over its last fifth, the training
phase's final evaluation and the transfer phase's, then the mean over seeds of each.

  scripts/ab_learning.py --old OLD/msol --new NEW/msol --config configs/taxi-msol.toml --seeds 1,2,3 \
      --set train.frames_per_task=140000 --set transfer.frames_per_task=20000
"""
import argparse
import csv
import json
import os
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor


def run(binary, config, seed, sets, out):
    cmd = [binary, "train", config, "--out", out, "--quiet", "--set", f"seed={seed}", "--set", "threads=1"]
    for s in sets:
        cmd += ["--set", s]
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
    done = subprocess.run(cmd, env=env, capture_output=True, text=True)
    if done.returncode != 0:
        sys.exit(f"ab_learning: {' '.join(cmd)} failed ({done.returncode}): {done.stderr.strip().splitlines()[-1:]}")
    return out


def figures(out):
    with open(os.path.join(out, "metrics.csv")) as f:
        rows = [r for r in csv.DictReader(f) if r["phase"] == "train" and r["train_return"] not in ("", "nan")]
    returns = [float(r["train_return"]) for r in rows]
    tail = returns[len(returns) * 4 // 5:] or returns
    with open(os.path.join(out, "summary.json")) as f:
        phases = json.load(f)["phases"]
    ev = lambda p: phases[p]["eval_return"] if phases.get(p) else float("nan")
    return [sum(returns) / max(len(returns), 1), sum(tail) / max(len(tail), 1), ev("train"), ev("transfer")]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--old", required=True)
    ap.add_argument("--new", required=True)
    ap.add_argument("--config", required=True)
    ap.add_argument("--seeds", default="1,2,3")
    ap.add_argument("--set", action="append", default=[])
    ap.add_argument("--jobs", type=int, default=2)
    a = ap.parse_args()
    seeds = [int(s) for s in a.seeds.split(",")]
    root = tempfile.mkdtemp(prefix="ab_learning.")
    jobs = [(name, binary, seed) for seed in seeds for name, binary in (("old", a.old), ("new", a.new))]
    with ThreadPoolExecutor(a.jobs) as pool:
        outs = list(pool.map(lambda j: run(j[1], a.config, j[2], a.set, os.path.join(root, f"{j[0]}-{j[2]}")), jobs))
    results = {(j[0], j[2]): figures(o) for j, o in zip(jobs, outs)}
    head = ["seed", "binary", "mean train return", "last fifth", "train eval", "transfer eval"]
    print(" | ".join(head))
    for seed in seeds:
        for name in ("old", "new"):
            print(" | ".join([str(seed), name] + [f"{v:.3f}" for v in results[(name, seed)]]))
    for name in ("old", "new"):
        cols = list(zip(*[results[(name, s)] for s in seeds]))
        print(" | ".join(["mean", name] + [f"{sum(c) / len(c):.3f}" for c in cols]))
    print(f"(runs in {root})")


if __name__ == "__main__":
    main()
