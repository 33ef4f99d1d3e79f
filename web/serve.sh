#!/usr/bin/env bash
# Serves web/dist/ (./web/build.sh makes it) on 127.0.0.1 and prints the address.
set -euo pipefail
cd "$(dirname "$0")/dist" 2>/dev/null || { echo "web/dist is missing: run ./web/build.sh first" >&2; exit 2; }
port="${1:-8080}"
echo "rafsim: http://127.0.0.1:$port/  (links: ?scenario=round3_analytic&autopilot=1&seed=7)"
# .wasm as application/wasm (Python's server knows it) so that browsers stream-compile it.
exec python3 -m http.server "$port" --bind 127.0.0.1
