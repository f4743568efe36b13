#!/usr/bin/env bash
# The README's results: the comparison (scripts/comparison.sh: every method x cases 1-3, 32 learners x 1000
# episodes, two runs at a time), then the evader-with-distance runs, the SB3 baselines and the report in docs/results.
#   bash scripts/final_sweep.sh [runs dir]        (default: runs)
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-runs}
F=$OUT/final
D=$OUT/distance
r() { name=$1; shift; [ -f "$name/results.json" ] && return 0
      python train.py "$@" learners=32 train.progress=false hydra.run.dir="$name" > "$name.log" 2>&1; }
mkdir -p "$F" "$D"
bash scripts/comparison.sh "$F" || echo "final_sweep: some comparison runs failed (above); going on" >&2
# §8's future work: the evader that sees the distance D (README, "The evader that learns when to turn")
for m in qlfis qlfis_robust; do
  r "$D/${m}_case3_distance_evader" method=$m game=case3_distance game.learners=evader
  r "$D/${m}_case3_evader" method=$m game=case3 game.learners=evader
done
r "$D/qlfis_case3_distance" method=qlfis game=case3_distance
# Stable-Baselines3 (pip install -e ".[sb3]"): PPO over 16 seeds; SAC over 16 seeds on a reduced budget
sb3() { name=$1; shift; [ -f "$name/results.json" ] && return 0
        python train.py "$@" learners=16 train.progress=false hydra.run.dir="$name" > "$name.log" 2>&1; }
if python -c "import stable_baselines3" 2> /dev/null; then
  sb3 "$F/ppo_case1" method=ppo game=case1
  sb3 "$F/sac_case1_10ep" method=sac game=case1 train.episodes=10 eval.every=5
else
  echo "Stable-Baselines3 is not installed: no PPO/SAC rows (pip install -e '.[sb3]')" >&2
fi
python -m fuzzytorch.report "$F" --out docs/results
python -m fuzzytorch.report "$D" --out docs/results/evader
