#!/usr/bin/python3
"""Per-seed verdicts of the option diagnostics for runs of `msol experiment`: the final transfer score, and
what the run's summary.json says about its options (the alarms `msol train` prints: a dead last hidden layer and
the collapse alarm at the end of option learning, on Moving Bandits where each option ends, and an option the
transfer masters leave unused). Prints a Markdown table per run and a tally of how the alarms agree with the
outcome (a failed seed: final transfer score below 0.9).

Usage: option_verdicts.py OUT RUN [RUN...]     (OUT as given to `msol experiment --out`)
"""
import json
import sys
from pathlib import Path


def verdict(summary: dict) -> dict:
    train = (summary.get("phases") or {}).get("train") or {}
    options = train.get("options") or {}
    dead = options.get("dead_features") or {}
    collapse = options.get("collapse") or {}
    goals = summary.get("option_goal_verdict") or {}
    transfer = (summary.get("phases") or {}).get("transfer") or {}
    floor, optimum = transfer.get("eval_floor_return"), transfer.get("eval_optimal_return")
    ret = transfer.get("eval_return")
    shares = ((transfer.get("options") or {}).get("share")) or []
    unused = [k for k, v in enumerate(shares) if v is not None and v < 0.01]
    unused_alarm = bool(goals) and not goals.get("alarm", True) and bool(unused)
    score = None
    if None not in (floor, optimum, ret) and optimum > floor:
        score = (ret - floor) / (optimum - floor)
    return {
        "return": ret,
        "score": score,
        "dead": dead.get("share"),
        "dead_alarm": bool(dead.get("fired")),
        "collapse_alarm": bool(collapse.get("fired")),
        "goal_alarm": bool(goals.get("alarm")),
        "goal_text": goals.get("text", "-"),
        "unused_alarm": unused_alarm,
        "unused": unused,
    }


def main(out: Path, runs: list) -> None:
    for run in runs:
        rows = []
        for seed_dir in sorted((out / "runs" / run).glob("seed*"), key=lambda p: int(p.name[4:])):
            f = seed_dir / "summary.json"
            if f.exists():
                rows.append((seed_dir.name, verdict(json.loads(f.read_text()))))
        print(f"**{run}** ({len(rows)} seeds)\n")
        print("| seed | transfer return | score | dead features | dead alarm | collapse alarm | goal alarm | "
              "unused at transfer | where the options end |")
        print("|---|---|---|---|---|---|---|---|---|")
        tally = {"failed": 0, "failed_flagged": 0, "good": 0, "good_flagged": 0}
        for name, v in rows:
            any_alarm = v["dead_alarm"] or v["collapse_alarm"] or v["goal_alarm"] or v["unused_alarm"]
            failed = v["score"] is not None and v["score"] < 0.9
            tally["failed" if failed else "good"] += 1
            if any_alarm:
                tally["failed_flagged" if failed else "good_flagged"] += 1
            fmt = lambda x, d=3: "-" if x is None else f"{x:.{d}f}"
            print(f"| {name[4:]} | {fmt(v['return'], 2)} | {fmt(v['score'])} | {fmt(v['dead'], 2)} | "
                  f"{'on' if v['dead_alarm'] else '-'} | {'on' if v['collapse_alarm'] else '-'} | "
                  f"{'on' if v['goal_alarm'] else '-'} | "
                  f"{'option ' + ','.join(map(str, v['unused'])) if v['unused_alarm'] else '-'} | {v['goal_text']} |")
        print(f"\nFailed seeds (score < 0.9): {tally['failed']}, of which an alarm fired for "
              f"{tally['failed_flagged']}; good seeds: {tally['good']}, of which an alarm fired for "
              f"{tally['good_flagged']}.\n")


if __name__ == "__main__":
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    main(Path(sys.argv[1]), sys.argv[2:])
