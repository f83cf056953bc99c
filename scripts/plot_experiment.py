#!/usr/bin/python3
"""Draws an experiment's figures from its results folder (written by `msol experiment`; docs/EXPERIMENTS.md).

<name>.png/.svg: one panel per [[panel]]; for every method each seed's evaluation curve as a thin line and the
median over seeds bold, with the median's 95% interval (a bootstrap over whole seeds) shaded and clipped to
[floor, optimum]; each method has its own marker, placed at staggered points so that curves drawn on top of each
other stay distinguishable; a curve that is a limit (the paper's "Distral(+action) limit": a long run's final
return) is drawn as one thin dotted line per seed and a bold dotted line at the median; the optimum of the
evaluation's start states as a dashed line. The legend sits below the axes, outside the curves.

<name>-scores.png/.svg: the same curves as normalised scores (each seed on its own scale: 0 at the family's floor,
1 at the optimum of its evaluation starts), the interquartile mean over seeds bold with its 95% whole-seed interval;
drawn when every run of the experiment has a score (an optimum).

<name>-profile.png/.svg: the performance profiles, one panel per [[panel]]: for every method the fraction of its
final scores (seeds x tasks) above tau, for tau in [0, 1], with the 95% whole-seed bootstrap band.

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

MARKERS = ["o", "s", "^", "D", "v", "P", "X", "*", "<", ">"]


def frames_label(v: float, _pos=None) -> str:
    """Frames on the x axis as 50k or 1.4M, so that six-digit ticks do not run into each other."""
    if abs(v) >= 1e6:
        return f"{v / 1e6:g}M"
    if abs(v) >= 1e3:
        return f"{v / 1e3:g}k"
    return f"{v:g}"


def number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        return math.nan


def read_rows(path: Path):
    if not path.exists():
        return []
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def method_key(entry) -> str:
    """The method's name in the CSV files: a limit's rows are 'LABEL (limit)'."""
    return entry["label"] + (" (limit)" if entry.get("limit") else "")


def clip(values, low, high):
    out = []
    for v in values:
        if math.isnan(v):
            out.append(v)
            continue
        if low is not None and not math.isnan(low):
            v = max(v, low)
        if high is not None and not math.isnan(high):
            v = min(v, high)
        out.append(v)
    return out


def legend_below(ax, title: str) -> None:
    handles, labels = ax.get_legend_handles_labels()
    if not handles:
        return
    ax.legend(handles, labels, loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=2, fontsize=7,
              title=title, title_fontsize=7, frameon=False)


# The two kinds of curve figure: returns (median bold) and normalised scores (IQM bold).
RETURNS = {"file": "curves.csv", "stat": "median", "seed_column": "return", "suffix": "", "ylabel": "evaluation return",
           "bold": "median"}
SCORES = {"file": "score_curves.csv", "stat": "iqm", "seed_column": "score", "suffix": "-scores",
          "ylabel": "normalised score (0 floor, 1 optimum)", "bold": "IQM"}


def read_curves(results_dir: Path, kind):
    bold = {}
    for row in read_rows(results_dir / kind["file"]):
        c = bold.setdefault((row["panel"], row["method"]), {"x": [], "m": [], "lo": [], "hi": []})
        c["x"].append(float(row["frames_per_task"]))
        c["m"].append(number(row.get(kind["stat"], "nan")))
        c["lo"].append(number(row.get(kind["stat"] + "_low", "nan")))
        c["hi"].append(number(row.get(kind["stat"] + "_high", "nan")))
    seeds = {}
    for row in read_rows(results_dir / "seed_curves.csv"):
        s = seeds.setdefault((row["panel"], row["method"]), {}).setdefault(row["seed"], {"x": [], "y": []})
        s["x"].append(float(row["frames_per_task"]))
        s["y"].append(number(row.get(kind["seed_column"], "nan")))
    return bold, seeds


def curves_figure(results_dir: Path, meta, kind=RETURNS) -> None:
    medians, seeds = read_curves(results_dir, kind)
    scores = kind is SCORES
    if scores and not any(not math.isnan(v) for c in medians.values() for v in c["m"]):
        return
    panels = meta["panels"]
    fig, axes = plt.subplots(1, len(panels), figsize=(5.6 * len(panels), 5.4), squeeze=False)
    for ax, panel in zip(axes[0], panels):
        optimum = 1.0 if scores else panel.get("optimum")
        curves = [e for e in panel["methods"] if not e.get("limit")]
        for i, entry in enumerate(panel["methods"]):
            key = (panel["title"], method_key(entry))
            color = f"C{i % 10}"
            marker = MARKERS[i % len(MARKERS)]
            if entry.get("limit") and scores:
                finals = [v for v in entry.get("seed_final_scores", []) if v is not None]
                for v in finals:
                    ax.axhline(v, color=color, linestyle=":", linewidth=0.8, alpha=0.6)
                if finals:
                    ax.axhline(sorted(finals)[len(finals) // 2], color=color, linestyle=":", linewidth=2.2,
                               label=f"{entry['label']} limit: each seed (thin)")
                continue
            if entry.get("limit"):
                finals = [v for v in entry.get("final_returns", []) if v is not None]
                for v in finals:
                    ax.axhline(v, color=color, linestyle=":", linewidth=0.8, alpha=0.6)
                if entry.get("final_median") is not None:
                    ax.axhline(entry["final_median"], color=color, linestyle=":", linewidth=2.2,
                               label=f"{entry['label']} limit: median (bold), each seed (thin)")
                continue
            for s in seeds.get(key, {}).values():
                ax.plot(s["x"], s["y"], color=color, linewidth=0.9, alpha=0.55)
            c = medians.get(key)
            if not c:
                continue
            keep = [k for k in range(len(c["x"])) if not math.isnan(c["m"][k])]
            x = [c["x"][k] for k in keep]
            m = [c["m"][k] for k in keep]
            floor = 0.0 if scores else entry.get("floor")
            lo = clip([c["lo"][k] for k in keep], floor, optimum)
            hi = clip([c["hi"][k] for k in keep], floor, optimum)
            # Staggered markers: with n curves, curve i marks points i, i + step, i + 2 step, ... (step >= n), so
            # that two curves drawn on top of each other show their markers at different points.
            step = max(len(curves), len(x) // 8, 1)
            start = curves.index(entry) % step
            ax.plot(x, m, color=color, linewidth=2.0, marker=marker, markersize=5, markevery=(start, step),
                    label=f"{entry['label']} ({entry.get('seeds_finished', '?')} seeds)")
            band = [k for k in range(len(x)) if not (math.isnan(lo[k]) or math.isnan(hi[k]))]
            if band:
                ax.fill_between([x[k] for k in band], [lo[k] for k in band], [hi[k] for k in band], color=color,
                                alpha=0.1, linewidth=0)
        if optimum is not None:
            ax.axhline(optimum, color="black", linestyle="--", linewidth=1, label="optimum")
        ax.set_title(panel["title"])
        ax.set_xlabel("frames per task")
        ax.xaxis.set_major_formatter(FuncFormatter(frames_label))
        ax.set_ylabel(kind["ylabel"])
        ax.grid(alpha=0.3)
        legend_below(ax, f"bold: {kind['bold']} over seeds, band: its 95% interval (whole-seed bootstrap, clipped to\n"
                         "[floor, optimum]); thin: each seed; markers tell overlapping curves apart")
    width = max(40, int(60 * len(panels)))
    what = "normalised scores" if scores else meta["title"]
    fig.suptitle(textwrap.fill(f'{meta["name"]}: {what}', width), fontsize=11)
    fig.tight_layout()
    for ext in ("png", "svg"):
        fig.savefig(results_dir / f'{meta["name"]}{kind["suffix"]}.{ext}', dpi=130, bbox_inches="tight")
    plt.close(fig)


def profile_figure(results_dir: Path, meta) -> None:
    profiles = {}
    for row in read_rows(results_dir / "profiles.csv"):
        p = profiles.setdefault((row["panel"], row["method"]), {"tau": [], "f": [], "lo": [], "hi": []})
        p["tau"].append(float(row["tau"]))
        p["f"].append(number(row["fraction_above"]))
        p["lo"].append(number(row["low"]))
        p["hi"].append(number(row["high"]))
    if not profiles:
        return
    panels = meta["panels"]
    fig, axes = plt.subplots(1, len(panels), figsize=(5.6 * len(panels), 5.0), squeeze=False)
    for ax, panel in zip(axes[0], panels):
        for i, entry in enumerate(panel["methods"]):
            p = profiles.get((panel["title"], method_key(entry)))
            if not p:
                continue
            color = f"C{i % 10}"
            ax.step(p["tau"], p["f"], where="post", color=color, linewidth=1.8,
                    linestyle=":" if entry.get("limit") else "-", marker=MARKERS[i % len(MARKERS)], markersize=4,
                    markevery=(i % 5, 5), label=method_key(entry))
            band = [k for k in range(len(p["tau"])) if not (math.isnan(p["lo"][k]) or math.isnan(p["hi"][k]))]
            if band:
                ax.fill_between([p["tau"][k] for k in band], [p["lo"][k] for k in band],
                                [p["hi"][k] for k in band], step="post", color=color, alpha=0.1, linewidth=0)
        ax.set_title(panel["title"])
        ax.set_xlabel("score tau (0 floor, 1 optimum)")
        ax.set_ylabel("fraction of final scores > tau")
        ax.set_xlim(0, 1)
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
        legend_below(ax, "runs x tasks above tau; band: 95% interval (whole-seed bootstrap);\n"
                         "markers tell overlapping curves apart")
    width = max(40, int(60 * len(panels)))
    fig.suptitle(textwrap.fill(f'{meta["name"]}: performance profiles of the final scores', width), fontsize=11)
    fig.tight_layout()
    for ext in ("png", "svg"):
        fig.savefig(results_dir / f'{meta["name"]}-profile.{ext}', dpi=130, bbox_inches="tight")
    plt.close(fig)


def main(results_dir: Path) -> None:
    meta = json.loads((results_dir / "results.json").read_text())
    curves_figure(results_dir, meta)
    curves_figure(results_dir, meta, SCORES)
    profile_figure(results_dir, meta)


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    main(Path(sys.argv[1]))
