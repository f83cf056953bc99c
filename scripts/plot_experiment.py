#!/usr/bin/python3
"""Draws an experiment's figure from its results folder (written by `msol experiment`): one panel per
[[panel]], a line per method (median over seeds) with the standard deviation shaded, as in the paper, a long
run's final return as a dotted line across the panel where a curve is a limit (the paper's "Distral(+action)
limit"), and the optimum of the evaluation's start states as a dashed line where it is known. Writes <name>.png
and <name>.svg.

Usage: plot_experiment.py RESULTS_DIR
"""
import csv
import json
import math
import sys
import textwrap
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.ticker import FuncFormatter  # noqa: E402


def frames_label(v: float, _pos=None) -> str:
    """Frames on the x axis as 50k or 1.4M, so that six-digit ticks do not run into each other."""
    if abs(v) >= 1e6:
        return f"{v / 1e6:g}M"
    if abs(v) >= 1e3:
        return f"{v / 1e3:g}k"
    return f"{v:g}"


def main(results_dir: Path) -> None:
    meta = json.loads((results_dir / "results.json").read_text())
    curves = {}
    with open(results_dir / "curves.csv", newline="") as f:
        for row in csv.DictReader(f):
            key = (row["panel"], row["method"])
            c = curves.setdefault(key, {"x": [], "median": [], "std": []})
            c["x"].append(float(row["frames_per_task"]))
            c["median"].append(float(row["median"]))
            c["std"].append(float(row["std"]))
    panels = meta["panels"]
    fig, axes = plt.subplots(1, len(panels), figsize=(5.2 * len(panels), 3.8), squeeze=False)
    for ax, panel in zip(axes[0], panels):
        for entry in panel["methods"]:
            method = entry["label"]
            if entry.get("limit"):
                if entry.get("final_median") is not None:
                    ax.axhline(entry["final_median"], color="grey", linestyle=":", linewidth=1.4,
                               label=f"{method} limit")
                continue
            c = curves.get((panel["title"], method))
            if not c:
                continue
            x, m, s = c["x"], c["median"], c["std"]
            keep = [i for i in range(len(x)) if not math.isnan(m[i])]
            x = [x[i] for i in keep]
            m = [m[i] for i in keep]
            s = [s[i] for i in keep]
            (line,) = ax.plot(x, m, label=method, linewidth=1.6)
            ax.fill_between(x, [a - b for a, b in zip(m, s)], [a + b for a, b in zip(m, s)],
                            color=line.get_color(), alpha=0.2, linewidth=0)
        if panel.get("optimum") is not None:
            ax.axhline(panel["optimum"], color="black", linestyle="--", linewidth=1, label="optimum")
        ax.set_title(panel["title"])
        ax.set_xlabel("frames per task")
        ax.xaxis.set_major_formatter(FuncFormatter(frames_label))
        ax.set_ylabel("evaluation return")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    width = max(40, int(60 * len(panels)))
    fig.suptitle(textwrap.fill(f'{meta["name"]}: {meta["title"]}', width), fontsize=11)
    fig.tight_layout()
    for ext in ("png", "svg"):
        fig.savefig(results_dir / f'{meta["name"]}.{ext}', dpi=130)


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    main(Path(sys.argv[1]))
