#!/usr/bin/env bash
# Builds the Python example entry: examples/guests/python/app.py -> $1 (default
# python-follow-the-crowd.wasm here). Pins componentize-py 0.25.1, installed into a venv under
# ${PATROL_TOOLS:-$HOME/.cache/patrol-tools}. `--stub-wasi` leaves the component with zero
# imports (without it, it would import 25 WASI interfaces and patrol would refuse it).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$here/../../.."
out="${1:-$here/python-follow-the-crowd.wasm}"
tools="${PATROL_TOOLS:-$HOME/.cache/patrol-tools}"
venv="$tools/componentize-py-0.25.1"
if [ ! -x "$venv/bin/componentize-py" ]; then
    python3 -m venv "$venv"
    "$venv/bin/pip" install --quiet componentize-py==0.25.1
fi
"$venv/bin/componentize-py" -d "$root/wit" -w adversary componentize --stub-wasi \
    -p "$here" app -o "$out"
echo "wrote $out"
