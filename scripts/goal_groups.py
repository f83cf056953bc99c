#!/usr/bin/python3
"""point-bandits option learning per goal group: for each run under DIR (DIR/VARIANT/seedN with metrics.csv or
metrics.csv.gz and summary.json), the mean training return of each goal's five tasks (even tasks: goal 0, odd:
goal 1) over the last five logged rows and at 200k frames per task, and the option alarm's verdict. The screen of
the point-bandits collapse study (docs/results/experiments/continuous/pb-collapse/screen) is read with it.

Usage: goal_groups.py DIR
"""
import csv
import glob
import gzip
import json
import os
import sys


def train_rows(run):
    f = os.path.join(run, "metrics.csv.gz")
    stream = gzip.open(f, "rt") if os.path.exists(f) else open(os.path.join(run, "metrics.csv"))
    return [r for r in csv.DictReader(stream) if r["phase"] == "train" and r["task_return_0"] != "nan"]


def group_mean(rows, parity):
    keys = [k for k in rows[0] if k.startswith("task_return_") and int(k.split("_")[-1]) % 2 == parity]
    values = [float(r[k]) for r in rows for k in keys]
    return sum(values) / len(values)


def main():
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    print("| variant | seed | goal 0 tasks | goal 1 tasks | at 200k frames (goal 0, goal 1) | option alarm |")
    print("|---|---|---|---|---|---|")
    for run in sorted(glob.glob(os.path.join(sys.argv[1], "*", "seed*")), key=lambda p: (p.split(os.sep)[-2], int(p.split("seed")[-1]))):
        if not os.path.exists(os.path.join(run, "summary.json")):
            continue
        rows = train_rows(run)
        last = rows[-5:]
        mid = [r for r in rows if abs(float(r["frames_per_task"]) - 200000) < 3000]
        verdict = json.load(open(os.path.join(run, "summary.json"))).get("option_goal_verdict", {})
        at200 = f"{group_mean(mid, 0):.1f}, {group_mean(mid, 1):.1f}" if mid else "-"
        alarm = ("fires: " + verdict.get("text", "")) if verdict.get("alarm") else "silent"
        print(f"| {run.split(os.sep)[-2]} | {run.split('seed')[-1]} | {group_mean(last, 0):.1f} | {group_mean(last, 1):.1f} "
              f"| {at200} | {alarm} |")


if __name__ == "__main__":
    main()
