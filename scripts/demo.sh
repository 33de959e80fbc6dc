#!/usr/bin/env bash
# The main job: set up, then run the predictor node with the shipped model beside map_publisher
# serving the shipped example map (separate processes, localhost only), collect the predicted
# paths, write demo_out/ros_paths.png, the heat map's demo_out/ros_heatmap.png and the completions'
# demo_out/ros_completions.png, and print how many arrived and the latency.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
mkdir -p demo_out
.venv/bin/python -m octnet_ros.demo --out demo_out/ros_paths.png
