#!/usr/bin/env bash
# Installs every Debian package msol needs (idempotent), then configures and builds into build/.
set -euo pipefail
cd "$(dirname "$0")/.."

PACKAGES=(
  cmake ninja-build g++ pkg-config
  ccache                                 # the compiler cache: warm rebuilds and CI (CMakeLists.txt, MSOL_CCACHE)
  libtorch-dev libopenblas0-pthread      # LibTorch 1.13 (CPU); OpenBLAS replaces the slow reference BLAS
  libcli11-dev libtomlplusplus-dev nlohmann-json3-dev libfmt-dev libspdlog-dev zlib1g-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  libgloo-dev                            # one run across processes (c10d ProcessGroupGloo, dist/distributed.cpp)
  libdnnl-dev                            # oneDNN's sgemm for the state layers (models/gemm.cpp)
  libmujoco-dev                          # MuJoCo 2.2 for the continuous-control families (envs/mujoco_env.h)
  python3-matplotlib                     # the figures of `msol experiment` and `msol render-options`
  pybind11-dev python3-dev python3-numpy python3-torch python3-pytest   # the Python API (build/python/msol)
  tmux                                   # the `msol watch` terminal test (tests/core/watch_test.cpp)
)
missing=()
for p in "${PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((${#missing[@]})); then
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  echo "setup: installing ${missing[*]}"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

BUILD_DIR="${BUILD_DIR:-build}"
cmake -S . -B "$BUILD_DIR" -G Ninja -DCMAKE_BUILD_TYPE="${BUILD_TYPE:-Release}" ${CMAKE_ARGS:-} >/dev/null
cmake --build "$BUILD_DIR" -j "${JOBS:-2}"
# `import msol` in Debian's /usr/bin/python3 without PYTHONPATH (a .pth file naming build/python).
scripts/python_path.sh "$BUILD_DIR"
