#!/usr/bin/env bash
# Where a PATROL training run's time goes: runs `patrol train` on a game under `perf record`
# and groups the samples' self time by part (physics, the policy's forward, the PPO update and
# value net, the episode loop, idle workers, ...), then prints the run's own split between
# training and the value-table evaluation (from its summary.json). Run by hand:
#   bash scripts/profile-train.sh GAME ITERATIONS
# Needs `perf` (Debian's linux-perf) and a release build.
set -euo pipefail
cd "$(dirname "$0")/.."
game="${1:?usage: profile-train.sh GAME ITERATIONS}"
iterations="${2:?usage: profile-train.sh GAME ITERATIONS}"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/patrol-target}"
cargo build --release -p patrol-cli
patrol="$CARGO_TARGET_DIR/release/patrol"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
perf record -q -F 499 -o "$work/perf.data" \
    "$patrol" train --game "$game" --method patrol --iterations "$iterations" --out "$work/run" \
    >/dev/null
perf report -i "$work/perf.data" --no-children --sort dso,symbol -g none --stdio 2>/dev/null \
    | python3 scripts/perf_parts.py "$work/run/summary.json"
