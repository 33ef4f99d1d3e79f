#!/usr/bin/env bash
# The browser test: builds the page if web/dist is missing, then web/test.mjs (Debian's
# Chromium, headless, driven by playwright-core: free play drawn without errors, the canvas
# following the window, held keys driving the robot, the exports as downloads, the scenario
# picker and the file button, every shipped scenario's report against `rafsim match`'s byte
# for byte, and `bench match` in the page beside native). Needs `chromium`, `nodejs` + `npm`
# and ImageMagick (`apt-get install chromium nodejs npm imagemagick`); playwright-core (npm, the
# version below) is installed once into ~/.cache/rafsim-web-tools. About 3 minutes.
#
#   ./web/test.sh                      everything
#   RAFSIM_WEB_TEST=free,open ./web/test.sh    some steps (free, picker, open, reports, bench)
#
# Not part of `cargo test`: the README's test command needs no wasm toolchain.
set -euo pipefail
cd "$(dirname "$0")/.."
target="${CARGO_TARGET_DIR:-$HOME/.cache/rafsim-target}"
tools="$HOME/.cache/rafsim-web-tools"
playwright=1.66.1
[ -f web/dist/rafsim_bg.wasm ] || ./web/build.sh
if [ "$(node -p "require('$tools/node/node_modules/playwright-core/package.json').version" 2>/dev/null)" != "$playwright" ]; then
  echo "== playwright-core $playwright (npm, once)"
  npm install --silent --no-audit --no-fund --prefix "$tools/node" "playwright-core@$playwright"
fi
CARGO_TARGET_DIR="$target" cargo build -q --release
RAFSIM_WEB_TOOLS="$tools/node" exec node web/test.mjs "$target/release/rafsim"
