#!/usr/bin/env bash
# Runs a small tournament (matching pennies: five MLP bots, the built-in uniform, adaptive and
# a trapping guest, and a file that is not a component), opens its report.html in headless
# Chromium and writes the screenshot to docs/tournament-report.png. Run by hand:
#   bash scripts/tournament-screenshot.sh
# Installs Debian's chromium if it is missing (needs root and the package registry).
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/patrol-target}"
cargo build --release --workspace --all-targets
patrol="$CARGO_TARGET_DIR/release/patrol"
source scripts/chromium.sh
ensure_chromium
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
mkdir "$work/entries"
i=0
for logit in -1 -0.3 0 0.4 1.2; do
    echo "[$logit, 0]" > "$work/p$i.json"
    "$patrol" new-bot --game matching-pennies --hidden "" --params "$work/p$i.json" \
        --out "$work/entries/mlp-$i.wasm" 2>/dev/null
    i=$((i + 1))
done
guests="$CARGO_TARGET_DIR/release/build"
for g in scripted_uniform adaptive bad_trap; do
    f="$(find "$guests" -path "*wasm32-unknown-unknown/release/patrol_$g.wasm" | head -1)"
    cp "$f" "$work/entries/$g.wasm"
done
echo "not a component" > "$work/entries/junk.wasm"
"$patrol" tournament --game matching-pennies --entries "$work/entries" --episodes 200 \
    --out "$work/t"
screenshot 1100,1300 3000 "$PWD/docs/tournament-report.png" "file://$work/t/report.html"
echo "wrote docs/tournament-report.png"
