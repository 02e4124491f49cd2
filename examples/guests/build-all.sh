#!/usr/bin/env bash
# Builds every example entry into DIR (default examples/guests/out), each only when its
# sources or the WIT changed (a stamp of their sha256 beside the output). Tools are pinned
# and installed by each language's build.sh under ${PATROL_TOOLS:-$HOME/.cache/patrol-tools}.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
out="${1:-$here/out}"
mkdir -p "$out"
for lang in python javascript c; do
    case "$lang" in
        python) file="python-follow-the-crowd.wasm"; src="$here/python/app.py" ;;
        javascript) file="javascript-win-stay-lose-shift.wasm"; src="$here/javascript/app.js" ;;
        c) file="c-tit-for-tat.wasm"; src="$here/c/app.c" ;;
    esac
    stamp="$(cat "$src" "$here/$lang/build.sh" "$here/../../wit/policy.wit" | sha256sum | cut -c1-16)"
    if [ -f "$out/$file" ] && [ "$(cat "$out/$file.stamp" 2>/dev/null)" = "$stamp" ]; then
        echo "$file is up to date"
        continue
    fi
    "$here/$lang/build.sh" "$out/$file"
    echo "$stamp" > "$out/$file.stamp"
done
