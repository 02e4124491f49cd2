#!/usr/bin/env bash
# A screenshot of a replay's last frame (the ball's path drawn over the table), taken in
# headless Chromium. Run by hand, e.g. for the README's Pong picture:
#   bash scripts/replay-screenshot.sh pong docs/bots/pong/p1.wasm docs/bots/pong/p2.wasm 3 docs/pong-replay.png
# Installs Debian's chromium if it is missing (needs root and the package registry).
set -euo pipefail
if [ $# -ne 5 ]; then
    echo "usage: $0 GAME P1 P2 SEED OUT.png" >&2
    exit 2
fi
game="$1" p1="$2" p2="$3" seed="$4" out="$5"
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/patrol-target}"
cargo build --release --workspace --all-targets
patrol="$CARGO_TARGET_DIR/release/patrol"
source scripts/chromium.sh
ensure_chromium
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
"$patrol" replay --game "$game" --p1 "$p1" --p2 "$p2" --seed "$seed" --out "$work/replay.html"
screenshot 950,720 2000 "$PWD/$out" "file://$work/replay.html#frame=end"
echo "wrote $out"
