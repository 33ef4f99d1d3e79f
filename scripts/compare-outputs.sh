#!/usr/bin/env bash
# Compares what two rafsim binaries write, byte for byte: every shipped scenario's match report,
# a sweep's CSV and table, `rafsim drive --localize` (estimates CSV, telemetry, plot, printout),
# a full match's TUM trajectories, and with --paper `rafsim paper --scale small`'s files (all but
# their measured timings). For a
# change that must not change behaviour (issue 27): build the binary before and after, then
#   scripts/compare-outputs.sh OLD_BINARY NEW_BINARY [--time-limit S] [--paper]
# Exit 0 when everything is the same, 1 (listing what differs) otherwise. Both binaries read
# the same default ML model (RAFSIM_CACHE, else the user's cache).
set -euo pipefail
cd "$(dirname "$0")/.."
if [ $# -lt 2 ]; then
  sed -n '2,8p' "$0" >&2
  exit 2
fi
old=$1 new=$2
shift 2
limit=30 paper=0
while [ $# -gt 0 ]; do
  case $1 in
    --time-limit) limit=$2; shift 2 ;;
    --paper) paper=1; shift ;;
    *) echo "unknown option $1" >&2; exit 2 ;;
  esac
done
work=$(mktemp -d)
trap '[ "${KEEP:-0}" = 1 ] || rm -rf "$work"' EXIT; echo "outputs in $work"
differs=0
same() { # what, file or folder A, file or folder B
  if diff -r "$2" "$3" > /dev/null; then
    echo "same     $1"
  else
    echo "DIFFERS  $1"
    differs=1
  fi
}
run_both() { # name, then the arguments; each binary's outputs go under $work/{old,new}/name
  local name=$1
  shift
  for side in old new; do
    local bin=$old
    [ $side = new ] && bin=$new
    local out="$work/$side/$name"
    mkdir -p "$out"
    # `{}` in the arguments stands for this side's output folder.
    local args=()
    for a in "$@"; do args+=("${a//\{\}/$out}"); done
    "$bin" "${args[@]}" > "$out/stdout" 2> "$out/stderr" || echo "exit $?" >> "$out/stdout"
    # Progress and timings are not outputs.
    : > "$out/stderr"
    sed -i -E '/^simulated .* in .* s \(.*real time\)$/d; /^[0-9]+ matches in .* s/d
      /: tables written in [0-9.]+ s$/d' "$out/stdout"
    # Nor are the output folder's own names.
    sed -i "s#$out#OUT#g" "$out/stdout"
  done
}
both() { # run_both, then compare
  run_both "$@"
  same "$1" "$work/old/$1" "$work/new/$1"
}
for s in levels/scenarios/*.ron; do
  n=$(basename "$s" .ron)
  both "match $n (--time-limit $limit)" match "$s" --time-limit "$limit" --report '{}/report.json'
done
both "match round1_truth, full, TUM" match levels/scenarios/round1_truth.ron --report '{}/report.json' \
  --trajectories '{}/tum'
both "sweep round1_ml_ekf, 2 seeds x 2 drivers" match levels/scenarios/round1_ml_ekf.ron \
  --seeds 1..2 --localizer analytic-ekf,ml2-ekf --time-limit 10 --csv '{}/sweep.csv'
both "drive tour --localize --plot" drive --level levels/robotatfactory4.ron \
  --route levels/routes/tour.ron --max-secs 12 --localize '{}/loc.csv' --plot '{}/plot.png' \
  --out '{}/telemetry.csv'
if [ $paper = 1 ]; then
  run_both "paper --scale small" paper --scale small --out '{}/results'
  # The tables' timings (training and response times, the datasets' generation) are measured,
  # not computed: left out, every other number compared.
  for side in old new; do
    d="$work/$side/paper --scale small/results/small"
    sed -i -E '/Training time|Response time|generated in/d' "$d"/*.md "$d"/*.csv
    sed -i -E 's/,[^,]*,[^,]*$//' "$d/models.csv"
    # (README.md holds the models table too; its other tables are compared whole in their files.)
    sed -i -E 's/\| [^|]* \| [^|]* \|$/|/' "$d/models.md" "$d/README.md"
  done
  same "paper --scale small (all but the timings)" "$work/old/paper --scale small" \
    "$work/new/paper --scale small"
fi
[ $differs = 0 ] && echo "all the same" || echo "some outputs differ"
exit $differs
