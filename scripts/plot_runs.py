#!/usr/bin/env python3
"""Plots deterministic evaluation return against frames per task for msol run directories.

Usage: scripts/plot_runs.py OUT.png --phase train|transfer [--optimum X] LABEL=RUN_DIR [LABEL=RUN_DIR ...]
Several run directories under one label (LABEL=DIR1,DIR2,...) are drawn as their median with the spread
(min to max) shaded, as the paper draws seeds. Needs Debian's python3-matplotlib.
"""
import argparse
import csv
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def eval_curve(run_dir, phase):
    xs, ys = [], []
    with open(f"{run_dir}/metrics.csv") as f:
        for row in csv.DictReader(f):
            if row["phase"] == phase and row["eval_return"] not in ("", "nan"):
                xs.append(int(row["frames_per_task"]))
                ys.append(float(row["eval_return"]))
    return xs, ys


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("out")
    p.add_argument("runs", nargs="+", help="LABEL=RUN_DIR[,RUN_DIR...]")
    p.add_argument("--phase", default="train", choices=["train", "transfer"])
    p.add_argument("--optimum", type=float, help="draw the optimal return as a dashed line")
    p.add_argument("--title", default="")
    a = p.parse_args()
    fig, ax = plt.subplots(figsize=(6, 4))
    for spec in a.runs:
        if "=" not in spec:
            sys.exit(f"plot_runs: '{spec}' is not LABEL=RUN_DIR")
        label, dirs = spec.split("=", 1)
        curves = [eval_curve(d, a.phase) for d in dirs.split(",")]
        n = min(len(c[0]) for c in curves)
        if n == 0:
            sys.exit(f"plot_runs: no {a.phase} evaluations in {dirs}")
        xs = curves[0][0][:n]
        cols = [sorted(c[1][i] for c in curves) for i in range(n)]
        med = [c[len(c) // 2] for c in cols]
        (line,) = ax.plot(xs, med, label=label)
        if len(curves) > 1:
            ax.fill_between(xs, [c[0] for c in cols], [c[-1] for c in cols], color=line.get_color(), alpha=0.2)
    if a.optimum is not None:
        ax.axhline(a.optimum, color="grey", linestyle="--", linewidth=1, label="optimum")
    ax.set_xlabel("frames per task")
    ax.set_ylabel("deterministic evaluation return")
    ax.set_title(a.title)
    ax.legend()
    fig.tight_layout()
    fig.savefig(a.out, dpi=100)


if __name__ == "__main__":
    main()
