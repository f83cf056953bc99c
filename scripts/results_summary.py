#!/usr/bin/env python3
"""The Results tables of docs/RESULTS.md and README.md, from the committed results.json files.

Reads docs/results/experiments/scale1/*/results.json (and docs/results/experiments/continuous/*/results.json where
they carry per-seed scores) and rewrites the text between marker comments:

  <!-- results:begin NAME --> ... <!-- results:end NAME -->

NAME is a figure's folder name (fig2a, ...): its full table in docs/RESULTS.md (per method the final score per
seed and k/n seeds at a score of 0.9 first, then median, IQM, mean and optimality gap with their intervals and
P(MSOL > method)); or `summary`: the README's compact table, where this script writes the "our result" column of
every row naming a figure (`Fig. 2a`, ...) that has a results.json and leaves the other columns and rows as they
are.

  scripts/results_summary.py          rewrite the blocks in place
  scripts/results_summary.py --check  exit 1 naming the first difference between the committed text and the json,
                                      or the first relative link of README.md or docs/*.md naming no file
"""
import argparse
import glob
import json
import math
import os
import re
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FILES = ["docs/RESULTS.md", "README.md"]
BLOCK = re.compile(r"(<!-- results:begin ([\w.-]+) -->\n)(.*?)(<!-- results:end \2 -->)", re.S)
THRESHOLD = 0.9


def load_results(root):
    out = {}
    for pattern in ("docs/results/experiments/scale1/*/results.json", "docs/results/experiments/continuous/*/results.json"):
        for f in sorted(glob.glob(os.path.join(root, pattern))):
            d = json.load(open(f))
            methods = [m for p in d.get("panels", []) for m in p.get("methods", [])]
            if methods and all("seed_final_scores" in m and "scores" in m for m in methods):
                out[os.path.basename(os.path.dirname(f))] = d
    return out


def wilson(k, n, z=1.96):
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    den = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (max(0.0, centre - half), min(1.0, centre + half))


def label(m):
    return m["label"] + (" (limit)" if m.get("limit") else "")


def frames(x):
    if x is None:
        return "never"
    if x >= 999500:
        return f"{x / 1e6:.2f}M"
    return f"{x / 1000:.0f}k"


def num(x, digits):
    text = f"{x:.{digits}f}"
    return text[1:] if text.startswith("-") and float(text) == 0 else text  # no "-0.000"


def ci(s):
    return f"{num(s['point'], 3)} [{num(s['low'], 3)}, {num(s['high'], 3)}]"


def reached(m):
    scores = m["seed_final_scores"]
    return sum(1 for s in scores if s is not None and s >= THRESHOLD), len(scores)


def improvement(panel, m):
    for p in panel.get("probability_of_improvement", []):
        if p["over"] == label(m):
            return ci(p)
    return "-"


def figure_table(d):
    lines = []
    for panel in d["panels"]:
        lines.append(f"**{panel['title']}** (optimum: median return {panel['methods'][0]['optimum']:.3f})")
        lines.append("")
        lines.append("| method | final score per seed | seeds at ≥ 0.9 [95% CI] | median [95% CI] | IQM [95% CI] | "
                     "mean [95% CI] | optimality gap [95% CI] | P(MSOL > method) [95% CI] | "
                     "frames to 0.9 (first evaluation at or above) | final return: median |")
        lines.append("|---|---|---|---|---|---|---|---|---|---|")
        for m in panel["methods"]:
            k, n = reached(m)
            lo, hi = wilson(k, n)
            seeds = " ".join("-" if s is None else num(s, 2) for s in m["seed_final_scores"])
            f = m["frames_to_90pct"]
            ft = f"{frames(f['median'])} ({f['reached']}/{f['seeds']} seeds reach it; evaluated every {frames(f['evaluation_interval'])})"
            if f.get("ties"):
                ft += "; tie with " + ", ".join(f["ties"])
            sc = m["scores"]
            lines.append(f"| {label(m)} | {seeds} | {k}/{n} [{lo:.2f}, {hi:.2f}] | {ci(sc['median'])} | {ci(sc['iqm'])} | "
                         f"{ci(sc['mean'])} | {ci(sc['optimality_gap'])} | {improvement(panel, m)} | {ft} | "
                         f"{num(m['final_median'], 3)} |")
        lines.append("")
    interval = d["panels"][0]["methods"][0]["scores"]["interval"]
    lines.append(f"Intervals: 95%, bootstrap over whole seeds ({interval}; every task of a drawn seed comes along); "
                 "seeds at ≥ 0.9: Wilson interval. P(MSOL > method): Mann-Whitney over runs, per task, averaged "
                 "over tasks, both methods' seeds resampled. Frames to 0.9: the median over seeds of each seed's "
                 "first evaluation at or above 0.9, never interpolated; equal values are ties.")
    return "\n".join(lines) + "\n"


def summary_cell(d):
    parts = []
    for panel in d["panels"]:
        items = []
        for i, m in enumerate(panel["methods"]):
            k, n = reached(m)
            item = f"{label(m)} {k}/{n}"
            if i == 0:
                item += f", IQM {ci(m['scores']['iqm'])}"
            items.append(item)
        text = "; ".join(items)
        parts.append(f"{panel['title']}: {text}" if len(d["panels"]) > 1 else text)
    return " · ".join(parts)


def summary_block(old, results):
    out = []
    for line in old.splitlines():
        cells = line.split(" | ")
        m = re.search(r"Fig\. (\d[a-c]?)\b", cells[0]) if line.startswith("| ") and len(cells) >= 4 else None
        name = f"fig{m.group(1)}" if m else None
        if name in results:
            cells[2] = summary_cell(results[name])
            line = " | ".join(cells)
        out.append(line)
    return "\n".join(out) + "\n"


def render(text, results, path):
    def repl(mo):
        name = mo.group(2)
        if name == "summary":
            body = summary_block(mo.group(3), results)
        elif name in results:
            body = figure_table(results[name])
        else:
            raise SystemExit(f"{path}: block {name} has no results.json with per-seed scores")
        return mo.group(1) + body + mo.group(4)
    return BLOCK.sub(repl, text)


LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")


def broken_links(root):
    """(file, target) of every relative Markdown link in README.md and docs/*.md that names no file."""
    out = []
    for path in [os.path.join(root, "README.md")] + sorted(glob.glob(os.path.join(root, "docs", "*.md"))):
        for target in LINK.findall(open(path, encoding="utf-8").read()):
            if re.match(r"[a-z]+:", target) or target.startswith("#"):
                continue
            if not os.path.exists(os.path.join(os.path.dirname(path), target.split("#")[0])):
                out.append((os.path.relpath(path, root), target))
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--check", action="store_true", help="compare only; exit 1 at the first difference")
    ap.add_argument("--root", default=ROOT, help="the repository (default: this script's)")
    args = ap.parse_args()
    results = load_results(args.root)
    status = 0
    if args.check:
        for path, target in broken_links(args.root):
            print(f"{path}: link to {target}, which does not exist", file=sys.stderr)
            return 1
    for rel in FILES:
        path = os.path.join(args.root, rel)
        text = open(path, encoding="utf-8").read()
        new = render(text, results, rel)
        if args.check:
            if new != text:
                a, b = text.splitlines(), new.splitlines()
                for i, (x, y) in enumerate(zip(a + [""] * len(b), b + [""] * len(a))):
                    if x != y:
                        print(f"{rel}:{i + 1}: committed\n  {x}\nbut the json gives\n  {y}", file=sys.stderr)
                        break
                return 1
        elif new != text:
            open(path, "w", encoding="utf-8").write(new)
            print(f"wrote {rel}")
    return status


if __name__ == "__main__":
    sys.exit(main())
