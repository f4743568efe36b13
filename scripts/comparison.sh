#!/usr/bin/env bash
# The paper's comparison as one command: qlfis, qlfis_robust, dai, qlearning, facl and rgfacl x cases 1-3, 32 learners
# x 1000 episodes each, and the classical control strategy in cases 1 and 2; then the report in OUT/report.
#
#   bash scripts/comparison.sh OUT                      # the full comparison
#   bash scripts/comparison.sh OUT train.episodes=100   # overrides for every run (here a shorter one)
#   CASES="case1" METHODS="qlfis dai" bash scripts/comparison.sh OUT   # a part of it (classical where its case is)
#
# Each run is `python train.py` in its own directory OUT/<method>_<case> (its output in OUT/<method>_<case>.log),
# two at a time (JOBS=2 by default, the cores of this machine), each process on one thread. Separate processes and
# not Hydra's joblib launcher: a sweep through it stops at the first job that exits non-zero, and here a failed run
# must not stop the others. A run whose results.json exists is not run again, so a second call completes an
# interrupted comparison. Exits non-zero naming the runs (or the report) that failed.
set -uo pipefail
if [ $# -lt 1 ]; then
  echo "usage: bash scripts/comparison.sh OUT [override ...]" >&2
  exit 2
fi
mkdir -p "$1" || exit 2
OUT=$(cd "$1" && pwd -P)  # OUT as the caller named it, before the script moves to the project's root
shift
cd "$(dirname "$0")/.."
OVERRIDES=("$@")
JOBS=${JOBS:-2}
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1  # one thread per process: two processes, two cores
mkdir -p "$OUT"
FAILED="$OUT/failed.txt"
rm -f "$FAILED"

run() {  # run NAME OVERRIDE...: one train.py run; its name goes to FAILED if it fails
  local name=$1
  shift
  [ -f "$OUT/$name/results.json" ] && return 0
  python train.py "$@" learners=32 train.progress=false "${OVERRIDES[@]}" hydra.run.dir="$OUT/$name" \
    > "$OUT/$name.log" 2>&1
  local code=$?
  [ $code -eq 0 ] || echo "$name (exit $code, see $OUT/$name.log)" >> "$FAILED"
}

CASES=${CASES:-case3 case2 case1}  # the longest first (case 3 trains both players): the two processes end together
METHODS=${METHODS:-dai qlearning qlfis qlfis_robust rgfacl facl}
RUNS=()
for c in $CASES; do
  for m in $METHODS; do RUNS+=("${m}_$c method=$m game=$c"); done
done
for c in $CASES; do
  [ "$c" = case3 ] || RUNS+=("classical_$c method=classical game=$c")  # the classical pursuer has no case 3
done

start=$(date +%s)
for spec in "${RUNS[@]}"; do
  while [ "$(jobs -rp | wc -l)" -ge "$JOBS" ]; do wait -n; done
  # shellcheck disable=SC2086  # spec is a name and overrides without spaces
  run $spec &
done
wait
if ! python -m fuzzytorch.report "$OUT" --out "$OUT/report" > "$OUT/report.log" 2>&1; then
  echo "report (see $OUT/report.log)" >> "$FAILED"
fi
echo "comparison: ${#RUNS[@]} runs and the report in $(( $(date +%s) - start )) s, $JOBS at a time: $OUT/report"
if [ -s "$FAILED" ]; then
  echo "comparison: failed:" >&2
  cat "$FAILED" >&2
  exit 1
fi
