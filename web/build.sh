#!/usr/bin/env bash
# Builds the game for the browser into web/dist/: index.html, rafsim.js and rafsim_bg.wasm
# (wasm-bindgen's output), model.bin (the default ML model, trained natively). On a fresh
# Debian machine it installs its own toolchain first (Debian's rustc for the web: std for
# wasm32 from source, LLVM's wasm backend, lld 22; wasm-bindgen-cli at the version in
# Cargo.lock). rustup's cargo stays the default for everything else.
#
#   ./web/build.sh          then   ./web/serve.sh
#
# The first build takes about 20 minutes on 2 cores (docs/benchmarks.md); later ones, seconds
# to minutes.
set -euo pipefail
cd "$(dirname "$0")/.."
root=$PWD
target="${CARGO_TARGET_DIR:-$HOME/.cache/rafsim-target}"
tools="$HOME/.cache/rafsim-web-tools"
dist="$root/web/dist"

say() { echo "== $*"; }

say "toolchain: Debian's rustc-web (wasm32 std from source) and lld 22"
pkgs="rustc-web cargo-web rust-web-src rust-web-llvm lld-22"
if ! dpkg -s $pkgs >/dev/null 2>&1; then
  sudo=""
  [ "$(id -u)" -eq 0 ] || sudo="sudo"
  $sudo apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends $pkgs
fi

# wasm-bindgen's CLI must be the version of the wasm-bindgen crate the build links.
bindgen_version=$(awk '/^name = "wasm-bindgen"$/ { getline; gsub(/version = |"/, ""); print; exit }' Cargo.lock)
bindgen="$tools/bin/wasm-bindgen"
if ! [ -x "$bindgen" ] || [ "$("$bindgen" --version | awk '{print $2}')" != "$bindgen_version" ]; then
  say "wasm-bindgen-cli $bindgen_version (once, a few minutes)"
  # Not --locked: its lock file wants crates this registry does not serve (../shared/stack.md).
  cargo install -q wasm-bindgen-cli --version "$bindgen_version" --root "$tools"
fi

say "the game for wasm32 (profile web: release, no debug info; rafsim with SIMD)"
# Its own target folder: another compiler's artefacts (the same one CI's wasm check uses).
# rafsim's own code (the renderer, the detector) with wasm's 128-bit SIMD, which every current
# browser runs (Chrome 91, Firefox 89, Safari 16.4): detect + pose 1.7x, render 1.2x faster
# in the page (docs/benchmarks.md). For this package only (profile-rustflags), so that
# turning it on or off rebuilds rafsim alone, not the 350 crates below it.
CARGO_TARGET_DIR="$target-wasm32" RUSTC_BOOTSTRAP=1 PATH="/usr/bin:$PATH" \
  /usr/bin/cargo build --profile web --bin rafsim --no-default-features --features web \
  --target wasm32-unknown-unknown -Zbuild-std=std,panic_abort \
  -Zprofile-rustflags --config 'profile.web.package.rafsim.rustflags=["-C", "target-feature=+simd128"]'

say "the default ML model (trained natively at first use, then cached)"
CARGO_TARGET_DIR="$target" cargo run -q --release -- level model levels/robotatfactory4.ron --out "$target/model.bin"

say "web/dist"
rm -rf "$dist.new"
mkdir -p "$dist.new"
"$bindgen" --target web --no-typescript --remove-name-section --out-dir "$dist.new" --out-name rafsim \
  "$target-wasm32/wasm32-unknown-unknown/web/rafsim.wasm"
cp web/index.html "$dist.new/"
cp "$target/model.bin" "$dist.new/model.bin"
rm -rf "$dist"
mv "$dist.new" "$dist"
wasm="$dist/rafsim_bg.wasm"
printf '%s: %s MB, %s MB gzipped; model.bin %s MB\n' "$dist" \
  "$(( $(stat -c %s "$wasm") / 1000000 ))" \
  "$(( $(gzip -9 -c "$wasm" | wc -c) / 1000000 ))" \
  "$(( $(stat -c %s "$dist/model.bin") / 1000000 ))"
