#!/usr/bin/env bash
# Leave-one-site-out on the real scenes (docs/RESULTS.md, issue 10): for each site, train the shipped
# recipe on Occ-Traj120's training maps plus the *other* sites' scenes, then score the node's default
# prediction on the held-out scene's test half with `octnet evaluate-tracks`. zara01 and zara02 are one
# street seen by one camera, so each is scored with a model that has seen neither.
#   bash scripts/real_scenes.sh [OUT_DIR]      (two trainings at a time, ~30 min on 2 cores)
#   EXTRA=--scene-symmetries bash scripts/real_scenes.sh runs/real_scenes_sym   (the shipped recipe)
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-runs/real_scenes}
D=../shared/datasets/occtraj120
R=../shared/datasets/realtracks-dev
TR=config/splits/occtraj120_train.txt
VA=config/splits/occtraj120_val.txt
RECIPE=(--method octnet-normal --dropout 0 --temperature 0.5 --feature-floor-quantile 0.05 ${EXTRA:-})
mkdir -p "$OUT"
scene() { echo "--scene $R/$1/map.yaml $R/$1/tracks.csv"; }
train() {  # name, scenes...
  local name=$1; shift
  local args=()
  for s in "$@"; do args+=($(scene "$s")); done
  [ -f "$OUT/$name.json" ] || OMP_NUM_THREADS=1 .venv/bin/octnet train --dataset $D --ids $TR --val-ids $VA \
    "${RECIPE[@]}" "${args[@]}" --quiet --out "$OUT/$name" > "$OUT/$name.log" 2>&1
}
train without_eth hotel zara01 zara02 &
train without_hotel eth zara01 zara02 &
wait
train without_zara eth hotel &
train all_scenes eth hotel zara01 zara02 &  # the shipped model's recipe, on every scene
wait
for s in eth hotel zara01 zara02; do
  case $s in zara*) model=without_zara ;; *) model=without_$s ;; esac
  OMP_NUM_THREADS=1 .venv/bin/octnet evaluate-tracks --map $R/$s/map.yaml --tracks $R/$s/tracks.csv --split test \
    --model "$OUT/$model" --json "$OUT/tracks_$s.json" | tee "$OUT/tracks_$s.md"
done
