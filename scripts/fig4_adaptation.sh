#!/usr/bin/env bash
# Paper Fig. 4b/c (adaptation to shifted landmarks) in one command: per seed, options are learnt once on the 12
# Taxi tasks (MSOL), then every method of the figure learns the 12 shifted tasks:
#   MSOL (soft options), hard options, hard options + primitives, flat from scratch, flat on MSOL's encoder.
# Hard options are the MSOL priors, fixed: the soft prior and the hard options are the same networks, as the
# figure's caption requires.
#
# Usage: scripts/fig4_adaptation.sh [--grid small|large] [--shift 1|2] [--seeds "1 2 3"] [--train-frames N]
#                                   [--transfer-frames N] [--eval-frames N] [--out DIR]
# Writes DIR/seed<S>/{train,msol,hard,hard-primitives,flat,flat-encoder}/ (run directories) and DIR/fig4.png.
# Re-running skips the runs that have finished and resumes the ones that were interrupted.
set -euo pipefail
cd "$(dirname "$0")/.."

grid=small shift=1 seeds="1" train_frames=1400000 transfer_frames=200000 eval_frames=5000 out=""
while (($#)); do
  case "$1" in
    --grid) grid="$2"; shift 2 ;;
    --shift) shift="$2"; shift 2 ;;
    --seeds) seeds="$2"; shift 2 ;;
    --train-frames) train_frames="$2"; shift 2 ;;
    --transfer-frames) transfer_frames="$2"; shift 2 ;;
    --eval-frames) eval_frames="$2"; shift 2 ;;
    --out) out="$2"; shift 2 ;;
    -h|--help) sed -n '2,12p' "$0"; exit 0 ;;
    *) echo "fig4_adaptation: unknown argument '$1' (see --help)" >&2; exit 2 ;;
  esac
done
case "$grid" in small) family=taxi ;; large) family=taxi-large ;; *) echo "fig4_adaptation: --grid is small or large" >&2; exit 2 ;; esac
out="${out:-runs/fig4-$grid-shift$shift}"
msol="${MSOL:-build/msol}"
[ -x "$msol" ] || { echo "fig4_adaptation: $msol not found; build first (scripts/setup.sh)" >&2; exit 2; }

# Runs one msol train invocation into DIR unless DIR has finished; resumes an interrupted DIR.
run() {
  local dir="$1"; shift
  if [ -f "$dir/summary.json" ]; then echo "fig4: $dir done"; return; fi
  if [ -d "$dir" ]; then "$msol" train --resume "$dir" --quiet; else "$msol" train "$@" --out "$dir" --quiet; fi
}

env_sets=(--set "env.family=$family" --set "env.shift=$shift" --set "transfer.frames_per_task=$transfer_frames"
          --set "eval.interval_frames=$eval_frames")
plots=()
declare -A curves
for s in $seeds; do
  d="$out/seed$s"
  mkdir -p "$d"
  run "$d/train" configs/taxi-msol.toml "${env_sets[@]}" --set phases=train --set "seed=$s" \
      --set "train.frames_per_task=$train_frames"
  common=("${env_sets[@]}" --set "seed=$s")
  run "$d/msol" configs/taxi-msol.toml "${common[@]}" --set phases=transfer --from "$d/train"
  run "$d/hard" configs/taxi-msol-frozen.toml "${common[@]}" --set phases=transfer --from "$d/train"
  run "$d/hard-primitives" configs/taxi-msol-frozen-primitives.toml "${common[@]}" --set phases=transfer --from "$d/train"
  run "$d/flat" configs/taxi-flat.toml "${common[@]}"
  run "$d/flat-encoder" configs/taxi-flat-encoder.toml "${common[@]}" --from "$d/train"
  for m in msol hard hard-primitives flat flat-encoder; do curves[$m]+="${curves[$m]:+,}$d/$m"; done
done
for m in msol hard hard-primitives flat flat-encoder; do plots+=("$m=${curves[$m]}"); done
optimum=$(python3 -c "import json,sys; print(json.load(open(sys.argv[1]))['phases']['transfer']['eval_optimal_return'])" \
          "$out/seed${seeds%% *}/msol/summary.json")
if ! /usr/bin/python3 -c "import matplotlib" 2>/dev/null; then
  echo "fig4: installing python3-matplotlib (Debian) for the plot"
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends python3-matplotlib >/dev/null || true
fi
if /usr/bin/python3 -c "import matplotlib" 2>/dev/null; then
  /usr/bin/python3 scripts/plot_runs.py "$out/fig4.png" --phase transfer --optimum "$optimum" \
      --title "Taxi ($grid grid), landmarks shifted by $shift" "${plots[@]}"
  echo "fig4: plot in $out/fig4.png"
else
  echo "fig4: runs in $out; python3-matplotlib could not be installed, so there is no plot"
fi
