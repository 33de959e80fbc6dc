#!/usr/bin/env bash
# People the robot sees (docs/RESULTS.md, issue 11), leave-one-site-out on the real scenes:
#  1. completions: `octnet evaluate-completions` on each scene's test half, with the model that never saw
#     the scene's site and the heading/speed noise fitted on the other sites' tracks;
#  2. learning: `octnet evaluate-tracks` on the test half with 0, 10, 30 and 100 % of the reference half fed
#     as observed finished tracks (--observed), then a table and a plot (scripts/plot_learning.py).
#   bash scripts/people.sh [MODELS_DIR] [OUT_DIR]   (MODELS_DIR: the models of scripts/real_scenes.sh)
#   PARTS="learning" bash scripts/people.sh ...      (any of: completions learning observed; default all three)
#   COMPLETION_FLAGS="--walk-on off" bash scripts/people.sh ...   (extra evaluate-completions flags)
set -euo pipefail
cd "$(dirname "$0")/.."
MODELS=${1:-runs/real_scenes}
OUT=${2:-runs/people}
R=../shared/datasets/realtracks-dev
PARTS=${PARTS:-completions learning observed}
read -r -a CFLAGS <<< "${COMPLETION_FLAGS:-}"
has() { [[ " $PARTS " == *" $1 "* ]]; }
mkdir -p "$OUT"
for s in eth hotel zara01 zara02; do
  case $s in zara*) model=without_zara; others="eth hotel" ;; *) model=without_$s; others=$(echo eth hotel zara01 zara02 | tr ' ' '\n' | grep -v "^$s$" | tr '\n' ' ') ;; esac
  noise=()
  for o in $others; do noise+=(--noise-from $R/$o/tracks.csv); done
  has completions && OMP_NUM_THREADS=1 .venv/bin/octnet evaluate-completions --map $R/$s/map.yaml --tracks $R/$s/tracks.csv --split test \
    --model "$MODELS/$model" "${noise[@]}" ${CFLAGS[@]+"${CFLAGS[@]}"} --json "$OUT/completions_$s.json" | tee "$OUT/completions_$s.md"
  has learning && for f in 0 0.1 0.3 1; do
    obs=(--observed $R/$s/tracks.csv --observed-split reference --observed-fraction $f)
    OMP_NUM_THREADS=1 .venv/bin/octnet evaluate-tracks --map $R/$s/map.yaml --tracks $R/$s/tracks.csv --split test \
      --model "$MODELS/$model" "${obs[@]}" --json "$OUT/learn_${s}_$f.json" > "$OUT/learn_${s}_$f.md"
  done
done
has learning && .venv/bin/python scripts/plot_learning.py "$OUT"
has learning && .venv/bin/python scripts/plot_learning.py "$OUT" --png /dev/null --heat $R/hotel "$MODELS/without_hotel" --heat-png docs/learning_heat.png > /dev/null
# completions in the building once the reference half was seen (beyond the issue)
has observed && for s in eth hotel zara01 zara02; do
  case $s in zara*) model=without_zara; others="eth hotel" ;; *) model=without_$s; others=$(echo eth hotel zara01 zara02 | tr " " "\n" | grep -v "^$s$" | tr "\n" " ") ;; esac
  noise=()
  for o in $others; do noise+=(--noise-from $R/$o/tracks.csv); done
  OMP_NUM_THREADS=1 .venv/bin/octnet evaluate-completions --map $R/$s/map.yaml --tracks $R/$s/tracks.csv --split test \
    --model "$MODELS/$model" "${noise[@]}" ${CFLAGS[@]+"${CFLAGS[@]}"} --observed $R/$s/tracks.csv --observed-split reference \
    --json "$OUT/completions_${s}_observed.json" > "$OUT/completions_${s}_observed.md"
done
exit 0
