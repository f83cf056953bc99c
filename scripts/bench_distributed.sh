#!/usr/bin/env bash
# Frames/s of one run of Taxi MSOL (12 tasks, the paper's networks) in one process and across 2 ranks on this
# machine, interleaved (the machine may be shared), with the median of each: the `fps` of the last metrics row
# (all tasks together, before the final evaluation).
# Usage: scripts/bench_distributed.sh [REPEATS=3] [FRAMES_PER_TASK=6000]
set -euo pipefail
cd "$(dirname "$0")/.."
MSOL=${MSOL:-build/msol}
REPEATS=${1:-3}
FRAMES=${2:-6000}
OUT=$(mktemp -d)
trap 'rm -rf "$OUT"' EXIT
SETS=(--set phases=train --set "train.frames_per_task=$FRAMES" --set eval.interval_frames=100000000
      --set log.interval_frames=1500 --set log.tensorboard=false --quiet)

last_fps() {  # the fps column of the last row of metrics.csv
  python3 - "$1/metrics.csv" <<'EOF'
import csv, sys
rows = list(csv.DictReader(open(sys.argv[1])))
print(f"{float(rows[-1]['fps']):.0f}")
EOF
}

run_one() {  # THREADS NAME
  "$MSOL" train configs/taxi-msol.toml "${SETS[@]}" --set "threads=$1" --out "$OUT/$2" >/dev/null
  last_fps "$OUT/$2"
}

run_two() {  # NAME
  local port=$((30000 + RANDOM % 20000))
  for r in 0 1; do
    WORLD_SIZE=2 RANK=$r MASTER_ADDR=127.0.0.1 MASTER_PORT=$port \
      "$MSOL" train configs/taxi-msol.toml "${SETS[@]}" --set threads=1 --out "$OUT/$1" >/dev/null &
  done
  wait
  last_fps "$OUT/$1"
}

declare -a one1 one2 two
for i in $(seq "$REPEATS"); do
  one1+=("$(run_one 1 "one1-$i")")
  two+=("$(run_two "two-$i")")
  one2+=("$(run_one 2 "one2-$i")")
  echo "round $i: 1 process 1 thread ${one1[-1]}, 2 ranks x 1 thread ${two[-1]}, 1 process 2 threads ${one2[-1]} frames/s"
done
median() { printf '%s\n' "$@" | sort -n | awk '{a[NR]=$1} END {print (NR % 2) ? a[(NR+1)/2] : (a[NR/2]+a[NR/2+1])/2}'; }
echo "median frames/s (all tasks): 1 process 1 thread $(median "${one1[@]}"), 2 ranks x 1 thread $(median "${two[@]}"), 1 process 2 threads $(median "${one2[@]}")"
