#!/usr/bin/env python3
"""The browser test (web/test.sh runs it): web/dist served on 127.0.0.1, opened in Debian's
headless Chromium with WebGL2 on SwiftShader.

1. Free play on the official field: no error in the page (console.error, a panic, an uncaught
   exception: index.html keeps them in #errors), and a canvas that is not blank (the
   screenshot's colours).
2. `?scenario=NAME&report=1` for every shipped scenario: the report in the page against
   `rafsim match NAME --report`, byte for byte (docs/reliability.md, "The desktop and the
   browser"); a difference fails, listed value by value (numbers within 1e-12 relative are
   marked: a platform's libm where math::det is not used).
"""
import functools
import html
import http.server
import json
import os
import re
import subprocess
import sys
import tempfile
import threading

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DIST = os.path.join(ROOT, "web", "dist")
RAFSIM = sys.argv[1]
CHROMIUM = os.environ.get("CHROMIUM", "chromium")
FLAGS = ["--headless", "--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
         "--enable-logging=stderr", "--v=0", "--window-size=1280,800"]


def serve():
    class Quiet(http.server.SimpleHTTPRequestHandler):
        def log_message(self, *args):
            pass

    handler = functools.partial(Quiet, directory=DIST)
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    return f"http://127.0.0.1:{server.server_address[1]}/"


def chromium(url, *extra, budget_ms=30000):
    """The page's DOM after `budget_ms` of virtual time, and the errors it kept (#errors:
    console.error, which a Rust panic's hook and Bevy's error logs write, and uncaught
    exceptions; Chromium's own log does not tell console.error from console.log)."""
    r = subprocess.run([CHROMIUM, *FLAGS, f"--virtual-time-budget={budget_ms}", "--dump-dom",
                        *extra, url], capture_output=True, text=True, timeout=600)
    m = re.search(r'<pre id="errors"[^>]*>(.*?)</pre>', r.stdout, re.S)
    errors = [l for l in html.unescape(m.group(1)).splitlines() if l.strip()] if m else [
        "the page has no #errors element"]
    errors = [e for e in errors if "Using exceptions for control flow" not in e]
    return r.stdout, errors


def numbers_close(a, b, path, diffs):
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            numbers_close(a.get(k), b.get(k), f"{path}.{k}", diffs)
    elif isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        for i, (x, y) in enumerate(zip(a, b)):
            numbers_close(x, y, f"{path}[{i}]", diffs)
    elif a != b:
        close = (isinstance(a, float) and isinstance(b, float)
                 and abs(a - b) <= 1e-12 * max(abs(a), abs(b)))
        diffs.append((path, a, b, close))


def main():
    if not os.path.exists(os.path.join(DIST, "rafsim_bg.wasm")):
        sys.exit("web/dist is missing: run ./web/build.sh")
    base = serve()
    failures = []
    with tempfile.TemporaryDirectory() as tmp:
        _, errors = chromium(base, budget_ms=20000)
        failures += [f"free play: error in the page: {e}" for e in errors]
        shot = os.path.join(tmp, "page.png")
        subprocess.run([CHROMIUM, *FLAGS, "--virtual-time-budget=20000",
                        f"--screenshot={shot}", base], capture_output=True, timeout=600)
        colours = int(subprocess.run(["convert", shot, "-format", "%k", "info:"],
                                     capture_output=True, text=True, check=True).stdout)
        print(f"free play: {len(errors)} errors in the page; "
              f"the screenshot has {colours} colours")
        if colours < 200:
            failures.append(f"free play: the canvas looks blank ({colours} colours)")
        names = sorted(f[:-4] for f in os.listdir(os.path.join(ROOT, "levels", "scenarios"))
                       if f.endswith(".ron"))
        for name in names:
            dom, errors = chromium(f"{base}?scenario={name}&report=1", budget_ms=600000)
            failures += [f"{name}: error in the page: {e}" for e in errors]
            m = re.search(r'<pre id="report">(.*?)</pre>', dom, re.S)
            if not m:
                status = re.search(r'<pre id="status"[^>]*>(.*?)</pre>', dom, re.S)
                failures.append(f"{name}: no report in the page; status: "
                                f"{html.unescape(status.group(1)) if status else '?'}")
                continue
            page = html.unescape(m.group(1))
            out = os.path.join(tmp, f"{name}.json")
            subprocess.run([RAFSIM, "match", f"levels/scenarios/{name}.ron", "--report", out],
                           cwd=ROOT, capture_output=True, check=False)
            native = open(out).read()
            if page == native:
                print(f"{name}: the page's report is the native one, byte for byte")
                continue
            diffs = []
            numbers_close(json.loads(native), json.loads(page), "report", diffs)
            close = sum(1 for d in diffs if d[3])
            print(f"{name}: the reports differ in {len(diffs)} values, {close} of them "
                  f"numbers within 1e-12 relative" if diffs else
                  f"{name}: the reports differ in their bytes, not in their values")
            for path, a, b, near in diffs:
                print(f"  {path}: native {a!r}, page {b!r}{'  (within 1e-12)' if near else ''}")
            failures.append(f"{name}: the page's report is not the native one")
    if failures:
        print("FAILED:\n" + "\n".join(failures))
        sys.exit(1)
    print("ok")


if __name__ == "__main__":
    main()
