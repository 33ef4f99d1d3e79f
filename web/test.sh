#!/usr/bin/env bash
# The browser test: builds the page if web/dist is missing, then web/test.py (headless
# Chromium: free play drawn without errors, and the page's report of every shipped scenario
# against `rafsim match`'s, byte for byte). Needs `chromium` and ImageMagick (`apt-get install chromium
# imagemagick`). Not part of `cargo test`: the README's test command needs no wasm toolchain.
set -euo pipefail
cd "$(dirname "$0")/.."
target="${CARGO_TARGET_DIR:-$HOME/.cache/rafsim-target}"
[ -f web/dist/rafsim_bg.wasm ] || ./web/build.sh
CARGO_TARGET_DIR="$target" cargo build -q --release
exec python3 web/test.py "$target/release/rafsim"
