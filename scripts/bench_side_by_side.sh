#!/usr/bin/env bash
# Do two learners share the machine well? Measures one configuration's training frames/s alone on core 0,
# then two independent runs at once on cores 0 and 1, and prints the ratio of their total frames/s to one
# alone (2.0 = perfect scaling; the target is >= 1.8).
#
#   scripts/bench_side_by_side.sh [MSOL_BINARY] [-- extra `msol bench` flags, e.g. --repeats 9]
#   CONFIG=moving-bandits-msol scripts/bench_side_by_side.sh build/msol
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
msol="${1:-$root/build/msol}"
[[ $# -gt 0 ]] && shift
[[ "${1:-}" == "--" ]] && shift
extra=("$@")
config="${CONFIG:-taxi-msol}"

if [[ ! -x "$msol" ]]; then
  echo "bench_side_by_side: no msol binary at $msol; build it (scripts/setup.sh) or pass its path" >&2
  exit 2
fi
cores="$(getconf _NPROCESSORS_ONLN)"  # not nproc: it follows OMP_NUM_THREADS
if [[ "$cores" -lt 2 ]]; then
  echo "bench_side_by_side: needs at least 2 cores, this machine has $cores" >&2
  exit 2
fi

tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT

# Runs one single-threaded measurement pinned to core $1, writing its JSON to $2.
measure() {
  taskset -c "$1" "$msol" bench --only "$config" --phase train --threads 1 --json --configs-dir "$root/configs" "${extra[@]}" >"$2"
}

# train_fps of the configuration from one `msol bench --json` line.
fps_of() {
  grep -o "\"train_fps\":{\"$config\":[0-9.eE+-]*" "$1" | sed 's/.*://'
}

echo "load before: $(cut -d' ' -f1-3 /proc/loadavg)"
measure 0 "$tmp/alone.json"
measure 0 "$tmp/a.json" &
pid_a=$!
measure 1 "$tmp/b.json" &
pid_b=$!
wait "$pid_a" "$pid_b"

alone="$(fps_of "$tmp/alone.json")"
a="$(fps_of "$tmp/a.json")"
b="$(fps_of "$tmp/b.json")"
awk -v alone="$alone" -v a="$a" -v b="$b" -v config="$config" 'BEGIN {
  printf "%s train_fps: alone %.0f; side by side %.0f + %.0f = %.0f; ratio %.2f (2.00 = perfect, target >= 1.80)\n",
         config, alone, a, b, a + b, (a + b) / alone
}'
