#!/usr/bin/env bash
# The recipe's four Table I cells (README: Where the goal stands), every counted seed at
# evaluation seed 0, beside the paper's rows: results/table1/recipe_cells.{md,json,png}.
# CNN+MLP: 64-wide LSTM, 600 epochs (w/: results/lstm64, results/lstm64_fresh; w/o:
# results/mlp64_wo, results/mlp64_wo_fresh). Spatial softmax: 800 epochs (w/: results/ss800,
# results/ss800_fresh; w/o: results/ss800_wo).
set -euo pipefail
cd "$(dirname "$0")/../../.."
source .venv/bin/activate
python tools/research/seed_spread.py --paper --force --out results/table1/recipe_cells \
  results/mlp64_wo/table1_e600/success.json results/mlp64_wo_fresh/table1_e600/success.json \
  results/lstm64/table1_e600/success.json results/lstm64_fresh/table1_e600/success.json \
  results/ss800_wo/table1_e800/success.json \
  results/ss800/table1/success.json results/ss800_fresh/table1_e800/success.json
