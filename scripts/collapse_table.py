#!/usr/bin/python3
"""The point-bandits collapse study's table (experiments/pb-collapse.toml): per variant, the seeds whose MSOL
transfer ends at 90% of the optimum or more (k/n with its Wilson 95% interval), the seeds whose options end one
per goal, whether the option alarm fired for every failed seed, and each seed's final score; from the runs'
summary.json in OUT (as given to `msol experiment --out`) or in a records folder.

Usage: collapse_table.py DIR RUN[:FIRST-LAST] [RUN...]
  DIR: OUT/runs or a records folder; RUN: a transfer run id, optionally with the seeds to count (e.g.
  pb-msol-prior01-squashed:16-30); without a range, every seed DIR holds.
"""
import json
import math
import sys
from pathlib import Path


def wilson(k, n, z=1.96):
    if n == 0:
        return (float("nan"), float("nan"))
    c = (k + z * z / 2) / (n + z * z)
    h = z * math.sqrt(k * (n - k) / n + z * z / 4) / (n + z * z)
    return (max(0.0, c - h), min(1.0, c + h))


def seed_rows(root: Path, run: str):
    rows = {}
    for d in sorted((root / run).glob("seed*")):
        f = d / "summary.json"
        if not f.exists():
            continue
        j = json.loads(f.read_text())
        t = j["phases"]["transfer"]
        score = (t["eval_return"] - t["eval_floor_return"]) / (t["eval_optimal_return"] - t["eval_floor_return"])
        v = j.get("option_goal_verdict") or {}
        rows[int(d.name[4:])] = (score, bool(v.get("alarm")), v.get("text", ""))
    return rows


def main():
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    root = Path(sys.argv[1])
    print("| variant (run) | seeds | transfer at 90% [Wilson 95%] | one option per goal | alarm on every failed seed | final score per seed |")
    print("|---|---|---|---|---|---|")
    for arg in sys.argv[2:]:
        run, _, span = arg.partition(":")
        rows = seed_rows(root, run)
        if span:
            first, _, last = span.partition("-")
            rows = {s: v for s, v in rows.items() if int(first) <= s <= int(last or first)}
            run = f"{run}` seeds `{span}"
        n = len(rows)
        k = sum(1 for s, _, _ in rows.values() if s >= 0.9)
        own = sum(1 for _, _, text in rows.values() if text == "each option reaches its own goal")
        lo, hi = wilson(k, n)
        failed = [s for s, (score, _, _) in rows.items() if score < 0.9]
        alarm_all = all(rows[s][1] for s in failed)
        per_seed = ", ".join(f"{s}: {rows[s][0]:.2f}{'*' if rows[s][1] else ''}" for s in sorted(rows))
        print(f"| `{run}` | {n} | {k}/{n} [{lo:.2f}, {hi:.2f}] | {own}/{n} | {'yes' if alarm_all else 'no'} "
              f"({len(failed)} failed) | {per_seed} |")
    print("\n(* the option alarm fired for the seed)")


if __name__ == "__main__":
    main()
