#!/usr/bin/env bash
# Do two learners share the machine well? Each round measures one configuration's training frames/s alone on
# core 0, alone on core 1, then two independent runs at once, one on each core. A round's ratio is the two
# runs' total frames/s over one run alone (the mean of the two cores alone, so a core that is slower on its own
# does not count as lost scaling; 2.0 = perfect, the target is >= 1.8). Prints every round, then the median.
#
#   scripts/bench_side_by_side.sh [MSOL_BINARY] [-- extra `msol bench` flags, e.g. --repeats 9]
#   ROUNDS=5 CONFIG=moving-bandits-msol scripts/bench_side_by_side.sh build/msol
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
msol="${1:-$root/build/msol}"
[[ $# -gt 0 ]] && shift
[[ "${1:-}" == "--" ]] && shift
extra=("$@")
config="${CONFIG:-taxi-msol}"
rounds="${ROUNDS:-3}"

if [[ ! -x "$msol" ]]; then
  echo "bench_side_by_side: no msol binary at $msol; build it (scripts/setup.sh) or pass its path" >&2
  exit 2
fi
if ! [[ "$rounds" =~ ^[1-9][0-9]*$ ]]; then
  echo "bench_side_by_side: ROUNDS=$rounds is not a positive whole number; set e.g. ROUNDS=3" >&2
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
  local v
  v="$(grep -o "\"train_fps\":{\"$config\":[0-9.eE+-]*" "$1" | sed 's/.*://')"
  if [[ -z "$v" ]]; then
    echo "bench_side_by_side: no train_fps for $config in msol bench's output; is $config a config in configs/?" >&2
    exit 1
  fi
  echo "$v"
}

echo "load before: $(cut -d' ' -f1-3 /proc/loadavg)"
for ((r = 1; r <= rounds; ++r)); do
  measure 0 "$tmp/alone0.json"
  measure 1 "$tmp/alone1.json"
  measure 0 "$tmp/a.json" &
  pid_a=$!
  measure 1 "$tmp/b.json" &
  pid_b=$!
  wait "$pid_a" "$pid_b"
  echo "$r $(fps_of "$tmp/alone0.json") $(fps_of "$tmp/alone1.json") $(fps_of "$tmp/a.json") $(fps_of "$tmp/b.json")" >>"$tmp/rounds"
  awk -v config="$config" '{
    alone = ($2 + $3) / 2
    printf "round %d: %s train_fps alone %.0f (core 0) and %.0f (core 1); side by side %.0f + %.0f = %.0f; ratio %.2f\n",
           $1, config, $2, $3, $4, $5, $4 + $5, ($4 + $5) / alone
  }' <(tail -n 1 "$tmp/rounds")
done
awk '{ print ($4 + $5) / (($2 + $3) / 2) }' "$tmp/rounds" | sort -g | awk -v n="$rounds" -v config="$config" '
  { v[NR] = $1 }
  END {
    median = (n % 2) ? v[(n + 1) / 2] : (v[n / 2] + v[n / 2 + 1]) / 2
    printf "%s: median ratio of %d rounds %.2f (min %.2f, max %.2f; 2.00 = perfect, target >= 1.80)\n",
           config, n, median, v[1], v[n]
  }'
