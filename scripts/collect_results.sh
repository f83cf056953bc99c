#!/usr/bin/env bash
# Copies the aggregated results of `msol experiment` (tables, curves, figures; not the run directories) into
# docs/results/experiments/<label>/, so that the README's numbers are traceable to committed CSVs.
# Usage: scripts/collect_results.sh OUT LABEL   (e.g. runs/experiments scale0.1)
set -euo pipefail
cd "$(dirname "$0")/.."
out="$1" label="$2"
dest="docs/results/experiments/$label"
mkdir -p "$dest"
for d in "$out"/results/*/; do
  name=$(basename "$d")
  mkdir -p "$dest/$name"
  find "$d" -maxdepth 2 -type f \( -name '*.csv' -o -name '*.md' -o -name '*.json' -o -name '*.png' -o -name '*.svg' \) |
    while read -r f; do rel="${f#$d}"; mkdir -p "$dest/$name/$(dirname "$rel")"; cp "$f" "$dest/$name/$rel"; done
done
echo "collected $(find "$dest" -type f | wc -l) files into $dest"
