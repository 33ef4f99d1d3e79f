#!/usr/bin/env bash
# Fills fuzz/corpus/<target>/ with one valid input each, from the repository's own files and the
# `rafsim` CLI (a rendered frame, a small dataset and a KNN model trained on it). Run from the
# repository root: `bash fuzz/seed.sh` (builds rafsim headless first).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --no-default-features --quiet
bin="${CARGO_TARGET_DIR:-target}/release/rafsim"
c=fuzz/corpus
mkdir -p $c/{level,route,camera_ron,camera_yaml,png,model,dataset,scenario,record,datagram}
cp levels/robotatfactory4.ron $c/level/official.ron
cp levels/routes/*.ron $c/route/
cp levels/cameras/*.ron $c/camera_ron/
cp levels/cameras/*.yaml $c/camera_yaml/
for s in levels/scenarios/*.ron; do
  sed 's#\.\./robotatfactory4\.ron#LEVEL#' "$s" > "$c/scenario/$(basename "$s")"
done
"$bin" render --level levels/robotatfactory4.ron --pose 0,0,90 --out $c/png/start.png
tmp=$(mktemp -d)
"$bin" dataset --level levels/robotatfactory4.ron --kind a --grid 0.3 --headings 4 --out "$tmp/a"
"$bin" train --data "$tmp/a" --approach 2 --model knn --out $c/model/knn.model
{ cat "$tmp/a/meta.json"; printf '\0'; cat "$tmp/a/observations.csv"; } > $c/dataset/a
# A match record: round 1 with the truth localizer, headless.
"$bin" match levels/scenarios/round1_truth.ron --record "$tmp/run.replay" >/dev/null
sed 's#\.\./robotatfactory4\.ron#LEVEL#g' "$tmp/run.replay" > $c/record/round1.replay
printf 'IWP' > $c/datagram/iwp
printf 'CTL\r\n' > $c/datagram/ctl
printf 'PING' > $c/datagram/ping
rm -rf "$tmp"
echo "seeded $c"
