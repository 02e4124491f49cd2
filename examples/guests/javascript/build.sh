#!/usr/bin/env bash
# Builds the JavaScript example entry: examples/guests/javascript/app.js -> $1 (default
# javascript-win-stay-lose-shift.wasm here). Pins jco 1.42 and componentize-js 0.23 (npm),
# installed under ${PATROL_TOOLS:-$HOME/.cache/patrol-tools}. `-d all` disables every WASI
# feature, so the component imports nothing.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$here/../../.."
out="${1:-$here/javascript-win-stay-lose-shift.wasm}"
tools="${PATROL_TOOLS:-$HOME/.cache/patrol-tools}/jco-1.42-componentize-js-0.23"
if [ ! -x "$tools/node_modules/.bin/jco" ]; then
    mkdir -p "$tools"
    (cd "$tools" && npm install --silent --no-audit --no-fund \
        @bytecodealliance/jco@1.42.0 @bytecodealliance/componentize-js@0.23.0)
fi
"$tools/node_modules/.bin/jco" componentize "$here/app.js" --wit "$root/wit" \
    --world-name adversary -d all --out "$out"
echo "wrote $out"
