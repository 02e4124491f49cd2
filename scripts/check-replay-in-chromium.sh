#!/usr/bin/env bash
# Records a replay of each kind (3-D bodies, macro timeline), opens each page in headless
# Chromium, takes a screenshot and checks it is not blank. Run by hand:
#   bash scripts/check-replay-in-chromium.sh [OUT_DIR]
# Installs Debian's chromium if it is missing (needs root and the package registry).
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-target/replay-check}"
mkdir -p "$out"
out="$(cd "$out" && pwd)"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/patrol-target}"
cargo build --release -p patrol-cli
patrol="$CARGO_TARGET_DIR/release/patrol"

source scripts/chromium.sh
ensure_chromium

"$patrol" replay --game 'sumo-ants(max_steps=200)' --p1 builtin:uniform --p2 builtin:uniform \
    --seed 1 --out "$out/sumo.html"
if "$patrol" replay --help >/dev/null && [ -n "$("$patrol" games | grep '^starcraft')" ] &&
    "$patrol" inspect builtin:starcraft-rush >/dev/null 2>&1; then
    "$patrol" replay --game starcraft --p1 builtin:starcraft-rush --p2 builtin:starcraft-tech \
        --seed 1 --out "$out/starcraft.html"
fi

for page in "$out"/*.html; do
    shot="${page%.html}.png"
    screenshot 1000,800 3000 "$shot" "file://$page"
    python3 - "$shot" <<'PY'
import struct, sys, zlib
path = sys.argv[1]
data = open(path, "rb").read()
assert data[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG"
pos, idat, w = 8, b"", 0
while pos < len(data):
    n, kind = struct.unpack(">I4s", data[pos:pos + 8])
    body = data[pos + 8:pos + 8 + n]
    if kind == b"IHDR":
        w, h, depth, ctype = struct.unpack(">IIBB", body[:10])
        assert depth == 8 and ctype in (2, 6), f"unexpected PNG format {depth} {ctype}"
        bpp = 3 if ctype == 2 else 4
    elif kind == b"IDAT":
        idat += body
    pos += 12 + n
raw = zlib.decompress(idat)
stride = w * bpp + 1
# Sample the first byte after each row's filter byte: with filters the bytes are deltas, so
# count distinct filtered rows instead, a robust proxy for "something is drawn".
rows = {raw[i * stride + 1:(i + 1) * stride] for i in range(h)}
print(f"{path}: {w}x{h}, {len(rows)} distinct rows")
assert len(rows) > 20, "the screenshot looks blank"
PY
done
echo "replay pages render: screenshots in $out"
