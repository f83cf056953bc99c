#!/usr/bin/python3
"""Do a trained run's options walk? For each option-learning run on the standard ant (ant-directions), each
option's greedy rollout (its prior's mean action, from the 4 start states `msol render-options` uses): the
distance the torso covers in the first 10 s (200 control steps of 0.05 s; a fall ends the rollout where it fell)
and its heading (the direction of the mean displacement over the starts, degrees from +x, anticlockwise).
A seed passes when every option walks at least 2 m and every two options' headings are at least 60 degrees apart
(issue 41's criterion); the table also counts the walking options with distinct headings.

Usage: ant_options.py [--msol build/msol] [--seconds 10] [--csv OUT.csv] [--plot OUT.png] RUN_DIR...
Each RUN_DIR is a training run (checkpoints/train-final.ckpt); its option maps are drawn into RUN_DIR/option-maps
unless that folder already holds option-paths.csv. --plot draws, per run, every option's path from each start
from above (the whole rollout, a dot where its first --seconds end, the 2 m circle around the start).
"""
import argparse
import csv
import math
import os
import subprocess
import sys

DT = 0.05  # Ant-v4: frame_skip 5 x timestep 0.01
MIN_DISTANCE = 2.0
MIN_SEPARATION = 60.0


def option_paths(run, msol):
    out = os.path.join(run, "option-maps")
    paths = os.path.join(out, "option-paths.csv")
    if not os.path.exists(paths):
        cmd = [msol, "render-options", run, "--out", out]
        done = subprocess.run(cmd, capture_output=True, text=True)
        if done.returncode != 0:
            sys.exit(f"ant_options: {' '.join(cmd)} failed: {done.stderr.strip()}")
    table = {}
    with open(paths) as f:
        for r in csv.DictReader(f):
            table.setdefault(int(r["option"]), {}).setdefault(int(r["layout"]), []).append(
                (int(r["step"]), float(r["x"]), float(r["y"])))
    return table


def displacement(points, steps):
    points = sorted(points)
    x0, y0 = points[0][1], points[0][2]
    upto = [p for p in points if p[0] <= steps]
    return upto[-1][1] - x0, upto[-1][2] - y0


def option_row(starts, steps):
    moves = [displacement(points, steps) for points in starts.values()]
    distance = sum(math.hypot(dx, dy) for dx, dy in moves) / len(moves)
    mx = sum(dx for dx, _ in moves) / len(moves)
    my = sum(dy for _, dy in moves) / len(moves)
    heading = math.degrees(math.atan2(my, mx))
    agreement = math.hypot(mx, my) / distance if distance > 0 else 0.0  # 1: every start went the same way
    return distance, heading, agreement


def angle_between(a, b):
    d = abs(a - b) % 360.0
    return min(d, 360.0 - d)


def distinct_walkers(rows):
    """The largest number of walking options whose headings are pairwise >= MIN_SEPARATION apart (greedy over
    the walkers sorted by distance: exact for the few options a run has)."""
    walkers = sorted((r for r in rows if r[0] >= MIN_DISTANCE), key=lambda r: -r[0])
    best = 0
    n = len(walkers)
    for mask in range(1, 1 << n):
        chosen = [walkers[i][1] for i in range(n) if mask >> i & 1]
        if all(angle_between(a, b) >= MIN_SEPARATION for i, a in enumerate(chosen) for b in chosen[i + 1:]):
            best = max(best, len(chosen))
    return best


def plot(runs, tables, verdicts, steps, seconds, out):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    fig, axes = plt.subplots(1, len(runs), figsize=(4.2 * len(runs), 4.6), squeeze=False)
    for ax, run, table, verdict in zip(axes[0], runs, tables, verdicts):
        for z in sorted(table):
            colour = colours[z % len(colours)]
            for i, points in enumerate(table[z].values()):
                points = sorted(points)
                x0, y0 = points[0][1], points[0][2]
                ax.plot([p[1] - x0 for p in points], [p[2] - y0 for p in points], "-", color=colour, linewidth=0.9,
                        alpha=0.7, label=f"option {z}" if i == 0 else None)
                at = [p for p in points if p[0] <= steps][-1]
                ax.plot([at[1] - x0], [at[2] - y0], "o", color=colour, markersize=4)
        ax.add_patch(plt.Circle((0, 0), MIN_DISTANCE, fill=False, linestyle="--", color="grey", linewidth=0.8))
        ax.plot([0], [0], "s", color="black", markersize=4)
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
        ax.set_xlabel("x - start (m)")
        ax.set_ylabel("y - start (m)")
        ax.set_title("/".join(os.path.normpath(run).split(os.sep)[-2:]) + ": " + verdict.split(":")[1].split("(")[0].strip(),
                     fontsize=9)
        ax.legend(fontsize=7, loc="best")
    fig.suptitle(f"each option's prior followed alone (mean actions) from 4 starts; dots: after {seconds:g} s; "
                 f"dashed: {MIN_DISTANCE:g} m", fontsize=10)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("runs", nargs="+")
    p.add_argument("--msol", default="build/msol")
    p.add_argument("--seconds", type=float, default=10.0)
    p.add_argument("--csv")
    p.add_argument("--plot")
    a = p.parse_args()
    steps = int(round(a.seconds / DT))
    records, passed = [], 0
    print(f"| run | option | distance in {a.seconds:g} s (m) | heading (deg) | agreement over starts |")
    print("|---|---|---|---|---|")
    verdicts, tables = [], []
    for run in a.runs:
        table = option_paths(run, a.msol)
        tables.append(table)
        rows = [option_row(table[z], steps) for z in sorted(table)]
        for z, (distance, heading, agreement) in enumerate(rows):
            print(f"| {run} | {z} | {distance:.2f} | {heading:.0f} | {agreement:.2f} |")
            records.append({"run": run, "option": z, "distance_m": f"{distance:.4f}", "heading_deg": f"{heading:.2f}",
                            "agreement": f"{agreement:.4f}"})
        separation = min((angle_between(rows[i][1], rows[j][1]) for i in range(len(rows))
                          for j in range(i + 1, len(rows))), default=180.0)
        ok = all(r[0] >= MIN_DISTANCE for r in rows) and separation >= MIN_SEPARATION
        passed += ok
        verdicts.append(f"{run}: {'passes' if ok else 'fails'} (slowest option {min(r[0] for r in rows):.2f} m, "
                        f"closest headings {separation:.0f} deg apart, {distinct_walkers(rows)} of {len(rows)} "
                        f"options walk in distinct directions)")
    print()
    for v in verdicts:
        print("- " + v)
    print(f"\n{passed}/{len(a.runs)} runs: every option walks >= {MIN_DISTANCE:g} m in {a.seconds:g} s, "
          f"headings >= {MIN_SEPARATION:g} deg apart")
    if a.plot:
        plot(a.runs, tables, verdicts, steps, a.seconds, a.plot)
    if a.csv:
        with open(a.csv, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(records[0]))
            w.writeheader()
            w.writerows(records)


if __name__ == "__main__":
    main()
