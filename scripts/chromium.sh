# Sourced by the screenshot scripts: headless Chromium, installed from Debian's packages if
# it is missing (needs root and the package registry).

# Installs chromium unless it is on the PATH.
ensure_chromium() {
    if ! command -v chromium >/dev/null; then
        apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium
    fi
}

# screenshot WIDTH,HEIGHT BUDGET_MS OUT.png URL: a screenshot of URL after BUDGET_MS of
# virtual time, in a throwaway profile.
screenshot() {
    local profile
    profile="$(mktemp -d)"
    chromium --headless --no-sandbox --disable-gpu --disable-quic --no-first-run \
        --disable-background-networking --disable-component-update --disable-sync \
        --user-data-dir="$profile" --window-size="$1" --virtual-time-budget="$2" \
        --screenshot="$3" "$4" 2>/dev/null
    rm -rf "$profile"
}
