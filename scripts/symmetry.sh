#!/usr/bin/env bash
# The symmetry search and the nearest-references proposal (docs/RESULTS.md, "Issue 10, continued"):
#   bash scripts/symmetry.sh [OUT_DIR] [LOSO_MODELS_DIR]
# 1. a development split of Occ-Traj120's *training* maps (192 / 64, split_ids seed 1): OCTNet trained on
#    the 192, scored on the 64 with the search off and on (the 64 validation maps stay out of every choice);
# 2. the real scenes leave-one-site-out with the models of scripts/real_scenes.sh (default runs/real_scenes):
#    `octnet evaluate-tracks` on the reference half (where the choice was made) and on the test half (reported),
#    search off and on.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-runs/symmetry}
LOSO=${2:-runs/real_scenes}
D=../shared/datasets/occtraj120
R=../shared/datasets/realtracks-dev
O=".venv/bin/octnet"
mkdir -p "$OUT"
.venv/bin/python - "$OUT" <<'PY'
import sys
from octnet_core.datasets import read_ids, split_ids
train, dev = split_ids(read_ids("config/splits/occtraj120_train.txt"), 64, seed=1)
open(f"{sys.argv[1]}/dev_train.txt", "w").write("\n".join(train) + "\n")
open(f"{sys.argv[1]}/dev_val.txt", "w").write("\n".join(dev) + "\n")
PY
[ -f "$OUT/dev_occ.json" ] || OMP_NUM_THREADS=1 $O train --method octnet-normal --dataset $D --ids "$OUT/dev_train.txt" \
  --val-ids "$OUT/dev_val.txt" --dropout 0 --temperature 0.5 --feature-floor-quantile 0.05 --quiet --out "$OUT/dev_occ"
for on in off on; do
  OMP_NUM_THREADS=1 $O evaluate --model "$OUT/dev_occ" --dataset $D --ids "$OUT/dev_val.txt" --num 50 --points 50 \
    --seed 0 --methods octnet,nearest-map --symmetry-search $on > "$OUT/dev_$on.md"
done
for split in reference test; do
  for s in eth hotel zara01 zara02; do
    case $s in zara*) model=without_zara ;; *) model=without_$s ;; esac
    for on in off on; do
      OMP_NUM_THREADS=1 $O evaluate-tracks --map $R/$s/map.yaml --tracks $R/$s/tracks.csv --split $split \
        --model "$LOSO/$model" --symmetry-search $on --json "$OUT/${split}_${s}_$on.json" > "$OUT/${split}_${s}_$on.md"
    done
  done
done
