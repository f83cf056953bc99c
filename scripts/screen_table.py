#!/usr/bin/python3
"""A screen's table from its runs' metrics: for each run directory (metrics.csv or metrics.csv.gz), the training
return (the mean over the phase's tasks of each task's logged episode return) and the greedy evaluation return
at the given frames per task (the logged row nearest to each, within 6k frames), and at the last row.

Usage: screen_table.py [--phase train] [--at 250000,500000,1000000] LABEL=RUN_DIR...
"""
import argparse
import csv
import gzip
import os


def rows_of(run):
    gz = os.path.join(run, "metrics.csv.gz")
    stream = gzip.open(gz, "rt") if os.path.exists(gz) else open(os.path.join(run, "metrics.csv"))
    with stream:
        return list(csv.DictReader(stream))


def task_mean(row):
    values = [float(v) for k, v in row.items() if k.startswith("task_return_") and v not in ("", "nan")]
    return sum(values) / len(values) if values else float("nan")


def nearest(rows, frames, key):
    best = None
    for r in rows:
        value = key(r)
        if value != value:  # NaN
            continue
        d = abs(int(r["frames_per_task"]) - frames)
        if d <= 6000 and (best is None or d < best[0]):
            best = (d, value)
    return "-" if best is None else f"{best[1]:.0f}"


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("runs", nargs="+", help="LABEL=RUN_DIR")
    p.add_argument("--phase", default="train")
    p.add_argument("--at", default="250000,500000,1000000")
    a = p.parse_args()
    at = [int(x) for x in a.at.split(",")]
    heads = [f"{f // 1000}k" for f in at]
    print("| run | frames done | training return at " + " / ".join(heads) + " | evaluation at " + " / ".join(heads)
          + " | last training, evaluation |")
    print("|---|---|---|---|---|")
    for spec in a.runs:
        label, run = spec.split("=", 1)
        rows = [r for r in rows_of(run) if r["phase"] == a.phase]
        train = [nearest(rows, f, task_mean) for f in at]
        ev = [nearest(rows, f, lambda r: float(r["eval_return"] or "nan")) for f in at]
        logged = [r for r in rows if task_mean(r) == task_mean(r)]
        evals = [r for r in rows if r["eval_return"] not in ("", "nan")]
        last = (f"{task_mean(logged[-1]):.0f}" if logged else "-") + ", " + (
            f"{float(evals[-1]['eval_return']):.0f}" if evals else "-")
        done = int(rows[-1]["frames_per_task"]) if rows else 0
        print(f"| {label} | {done // 1000}k | {' / '.join(train)} | {' / '.join(ev)} | {last} |")


if __name__ == "__main__":
    main()
