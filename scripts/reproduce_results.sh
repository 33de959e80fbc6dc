#!/usr/bin/env bash
# Reproduce docs/RESULTS.md: train the paper's recipe (Normal, Laplace) and score it, then the
# comparison of every method's model in one run (shipped models; RETRAIN=1 trains them first
# into runs/models, SHIPPED=1 into the package) and the Fig. 5-like picture.
# About an hour on 2 CPU cores (about three more with RETRAIN=1). Writes runs/ (models, logs, tables).
set -euo pipefail
cd "$(dirname "$0")/.."
D=${DATASET:-../shared/datasets/occtraj120}
TR=config/splits/occtraj120_train.txt
VA=config/splits/occtraj120_val.txt
O=.venv/bin/octnet
mkdir -p runs
# The paper's recipe: Q=10 (not given in the paper), no augmentation, torch-default BatchNorm
# (eps 1e-5, momentum 0.1) with no recalibration, 10 epochs over the trajectories in batches of 32
# (2780 passes over 256 maps x 32 maps per step x 1 trajectory each = 10 x 71,100 draws).
for dist in normal laplace; do
  $O train --dataset $D --ids $TR --val-ids $VA --dist $dist --components 10 --bn-eps 1e-5 --bn-momentum 0.1 \
    --no-bn-recalibrate --maps-per-batch 32 --trajectories-per-map 1 --epochs 2780 --quiet \
    --out runs/paper_$dist 2> runs/paper_$dist.log
  $O evaluate --model runs/paper_$dist --dataset $D --ids $VA --num 50 --points 50 --seed 0 \
    --temperature 1 > runs/paper_$dist.md
done
cat runs/paper_normal.md runs/paper_laplace.md
# Issue 4: the comparison. Train every method's model (as shipped in octnet_core/data/models;
# SHIPPED=1 writes them there, otherwise to runs/models), then score all of them in one run and
# draw raw samples on three validation maps (docs/RESULTS.md, "Comparison").
M=runs/models
[ "${SHIPPED:-0}" = 1 ] && M=octnet_core/data/models
mkdir -p $M
if [ "${RETRAIN:-0}" = 1 ]; then
  # the shipped default's command (README, "Default model")
  # phi alone (the network for windows unlike the training maps), then the network that also reads the image
  # at three seeds on the same references, joined into one ensemble; the CVAE and the GAN get as many trainings
  OCT=(--method octnet-normal --dataset $D --ids $TR --val-ids $VA --dropout 0 --temperature 0.5
       --feature-floor-quantile 0.05 --whiten --zoom 2 3 4 --quiet)
  P=runs/models_parts
  $O train "${OCT[@]}" --out $P/octnet-phi
  for s in 0 1 2; do
    $O train "${OCT[@]}" --image-features 128 --phi-model $P/octnet-phi --lr 3e-4 --seed $s --zoom-seed 0 --out $P/octnet-img$s
    $O train --method gan --dataset $D --ids $TR --seed $s --quiet --out $P/gan$s
    $O train --method cvae --dataset $D --ids $TR --seed $s --quiet --out $P/cvae$s
  done
  $O ensemble $P/octnet-img0 $P/octnet-img1 $P/octnet-img2 --temperature 0.25 --out $M/octnet-normal
  $O ensemble $P/gan0 $P/gan1 $P/gan2 --out $M/gan
  $O ensemble $P/cvae0 $P/cvae1 $P/cvae2 --out $M/cvae
  $O train --method unconditional --dataset $D --ids $TR --val-ids $VA --dropout 0 --temperature 0.5 --quiet --out $M/unconditional
  $O train --method octnet-laplace --dataset $D --ids $TR --val-ids $VA --dropout 0 --temperature 0.5 --quiet --out $M/octnet-laplace
  $O train --method nearest-map --dataset $D --ids $TR --quiet --out $M/nearest-map
  for n in octnet-normal unconditional octnet-laplace gan cvae nearest-map; do FOR="${FOR:-} --model-for $n=$M/$n"; done
fi
$O evaluate --dataset $D --ids $VA --num 50 --points 50 --seed 0 ${FOR:-} \
  --methods octnet-laplace,octnet-normal,gan,cvae,nearest-map,unconditional,floor --json runs/comparison.json \
  > runs/comparison.md
$O plot --compare octnet-normal,octnet-laplace,gan,cvae --dataset $D --ids config/splits/fig5_maps.txt --num 50 --seed 0 ${FOR:-} \
  --out docs/fig5_samples.png
cat runs/comparison.md
