#!/usr/bin/env bash
# Makes Debian's python3 (/usr/bin/python3) find the msol package of a build without PYTHONPATH: writes msol.pth
# (one line, the build's python/ folder) into its site folder for local packages (/usr/local/lib/python3.X/
# dist-packages), or into SITE if given. The last build to run it is the one `import msol` finds.
#   scripts/python_path.sh [BUILD_DIR [SITE]]
set -euo pipefail
cd "$(dirname "$0")/.."
build="${1:-build}"
site="${2:-$(/usr/bin/python3 -c 'import site; print(site.getsitepackages()[0])')}"
[[ -d "$build/python/msol" ]] || { echo "$0: $build/python/msol does not exist; build first (scripts/setup.sh)" >&2; exit 1; }
mkdir -p "$site"
(cd "$build/python" && pwd) > "$site/msol.pth"
echo "python_path: $site/msol.pth -> $(cat "$site/msol.pth")"
