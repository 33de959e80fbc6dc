#!/usr/bin/env bash
# Set up and run the whole test suite (the README's test command; CI calls it too).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
.venv/bin/python -m pytest -q "$@"
