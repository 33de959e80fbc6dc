#!/usr/bin/env bash
# The main job: sample 50 trajectories with the shipped model on the shipped example map,
# write demo_out/paths.json and a picture demo_out/paths.png, and print a summary.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
mkdir -p demo_out
.venv/bin/octnet generate --map octnet_core/data/example_office.yaml --num 50 --points 50 --seed 0 \
  --out demo_out/paths.json --plot demo_out/paths.png
