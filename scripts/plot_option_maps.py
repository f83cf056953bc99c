#!/usr/bin/python3
"""Draws the options of a trained run (written by `msol render-options`), as the paper's Fig. 3: per option,
before (top) and after pickup (bottom), the most likely action per cell (an arrow whose length is its
probability; a square for pickup/dropoff) and the termination probability per cell (shading). Walls are grey,
landmarks lettered. Moving Bandits and the MuJoCo bodies: per start layout, the goals and where each option
leads; with continuous actions also an episode of the whole greedy policy of one task, coloured by option.
Writes option-maps.png and option-maps.svg into the folder.

Usage: plot_option_maps.py DIR
"""
import csv
import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402

ARROWS = {"up": (0, -1), "down": (0, 1), "right": (1, 0), "left": (-1, 0)}
COLOURS = plt.rcParams["axes.prop_cycle"].by_key()["color"]


def draw_map(ax, rows):
    h, w = len(rows), len(rows[0])
    for y in range(h):
        for x in range(w):
            ch = rows[y][x]
            if ch == "#":
                ax.add_patch(Rectangle((x - 0.5, y - 0.5), 1, 1, color="0.8", linewidth=0))
            elif ch.isalpha():
                ax.text(x, y, ch, ha="center", va="center", fontsize=13, color="0.6", weight="bold")
    ax.set_xlim(-0.5, w - 0.5)
    ax.set_ylim(h - 0.5, -0.5)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])


def grid_figure(meta, cells, out):
    m = meta["num_options"]
    fig, axes = plt.subplots(4, m, figsize=(2.4 * m, 9.6), squeeze=False)
    for z in range(m):
        for p in (0, 1):
            ax_a, ax_t = axes[2 * p][z], axes[2 * p + 1][z]
            draw_map(ax_a, meta["map"])
            draw_map(ax_t, meta["map"])
            for c in cells:
                if c["option"] != z or c["passenger"] != p:
                    continue
                x, y, prob, name = c["x"], c["y"], c["action_prob"], c["action_name"]
                colour = COLOURS[c["action"] % len(COLOURS)]
                if name in ARROWS:
                    dx, dy = ARROWS[name]
                    ax_a.arrow(x - 0.35 * dx * prob, y - 0.35 * dy * prob, 0.7 * dx * prob, 0.7 * dy * prob,
                               width=0.06, head_width=0.25, length_includes_head=True, color=colour)
                elif name == "pickup/dropoff":
                    s = 0.6 * prob
                    ax_a.add_patch(Rectangle((x - s / 2, y - s / 2), s, s, color=colour))
                else:
                    ax_a.text(x, y, name[:2], ha="center", va="center", fontsize=7, color=colour)
                ax_t.add_patch(Rectangle((x - 0.5, y - 0.5), 1, 1, color="tab:red", alpha=min(1.0, c["termination"]),
                                         linewidth=0))
            when = "after pickup" if p else "before pickup"
            ax_a.set_title(f"option {z}: action, {when}", fontsize=8)
            ax_t.set_title(f"option {z}: termination, {when}", fontsize=8)
    fig.suptitle(f'{meta["family"]}: {meta["policy"]}', fontsize=10)
    fig.tight_layout()
    for ext in ("png", "svg"):
        fig.savefig(out / f"option-maps.{ext}", dpi=120)


def paths_figure(meta, rows, master, out):
    """Per start layout: the goals (bandit families), where each option leads, and (continuous families) the whole
    greedy policy's episode of one task, coloured by the option it ran. Moving Bandits keeps its image axes
    (y down, arena 0..400); the MuJoCo bodies are drawn in world coordinates (y up) on limits that fit."""
    layouts = meta["layouts"]
    rows_of = 2 if master else 1
    fig, axes = plt.subplots(rows_of, len(layouts), figsize=(3.2 * len(layouts), 3.4 * rows_of), squeeze=False)
    discrete = meta["family"] == "moving-bandits"
    radius = meta.get("goal_radius") or (50.0 if discrete else 0.0)

    def frame(ax, layout, points):
        for g, (gx, gy) in enumerate(layout["goals"]):
            ax.add_patch(plt.Circle((gx, gy), radius, color="0.85"))
            ax.text(gx, gy, f"goal {g}", ha="center", va="center", fontsize=7)
        if discrete:
            ax.plot([200], [200], marker="s", color="black")
            ax.set_xlim(-50, 450)
            ax.set_ylim(450, -50)
        else:
            xs = [p[0] for p in points] + [g[0] for g in layout["goals"]]
            ys = [p[1] for p in points] + [g[1] for g in layout["goals"]]
            pad = radius + 0.1 * max(max(xs) - min(xs), max(ys) - min(ys), 0.05)
            half = 0.5 * max(max(xs) - min(xs), max(ys) - min(ys)) + pad
            cx, cy = 0.5 * (max(xs) + min(xs)), 0.5 * (max(ys) + min(ys))
            ax.set_xlim(cx - half, cx + half)
            ax.set_ylim(cy - half, cy + half)
            ax.plot([points[0][0]], [points[0][1]], marker="s", color="black")
        ax.set_aspect("equal")

    for l, layout in enumerate(layouts):
        ax = axes[0][l]
        every = []
        for z in range(meta["num_options"]):
            pts = [(float(r["x"]), float(r["y"])) for r in rows if int(r["layout"]) == l and int(r["option"]) == z]
            every += pts
            ax.plot([p[0] for p in pts], [p[1] for p in pts], marker=".", markersize=3, color=COLOURS[z % len(COLOURS)],
                    label=f"option {z}")
        frame(ax, layout, every)
        ax.set_title(f"start {l}: each option alone", fontsize=9)
        ax.legend(fontsize=7)
        if master:
            ax = axes[1][l]
            steps = [r for r in master if int(r["layout"]) == l]
            pts = [(float(r["x"]), float(r["y"])) for r in steps]
            for t in range(1, len(steps)):
                z = int(steps[t]["option"])
                ax.plot([pts[t - 1][0], pts[t][0]], [pts[t - 1][1], pts[t][1]], color=COLOURS[z % len(COLOURS)], lw=2)
            for z in sorted({int(r["option"]) for r in steps[1:]}):
                ax.plot([], [], color=COLOURS[z % len(COLOURS)], lw=2, label=f"option {z}")
            frame(ax, layout, pts)
            ax.set_title(f'start {l}: master of {meta["master_task"]}', fontsize=9)
            ax.legend(fontsize=7)
    how = "most likely actions" if discrete else "mean actions"
    fig.suptitle(f'{meta["family"]}: {meta["policy"]}, {how} from each start', fontsize=10)
    fig.tight_layout()
    for ext in ("png", "svg"):
        fig.savefig(out / f"option-maps.{ext}", dpi=120)


def main(out: Path) -> None:
    meta = json.loads((out / "option-maps.json").read_text())
    if (out / "option-maps.csv").exists():
        with open(out / "option-maps.csv", newline="") as f:
            cells = [{k: (v if k == "action_name" else float(v) if "." in v else int(v)) for k, v in r.items()}
                     for r in csv.DictReader(f)]
        grid_figure(meta, cells, out)
    else:
        with open(out / "option-paths.csv", newline="") as f:
            rows = list(csv.DictReader(f))
        master = []
        if (out / "option-master.csv").exists():
            with open(out / "option-master.csv", newline="") as f:
                master = list(csv.DictReader(f))
        paths_figure(meta, rows, master, out)


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    main(Path(sys.argv[1]))
