#!/usr/bin/env bash
# results/table1_recon, re-scheduled at 19:00 UTC (the tool's seed-major order would have left
# ss-wo-s1 to start alone at about 19:50): the two ss-wo trainings side by side (ss-wo-s0
# resumed from its last.pt), then the two seed-1 CNN+MLP trainings. Same commands otherwise.
cd /work/main && source .venv/bin/activate && export MUJOCO_GL=egl
common=(--out runs/table1_recon --data runs/table1_flow/data
  --config results/image_noise/train_reconstruction.toml --checkpoint average --seeds 0 1 --parallel 2
  --train-minutes 0 70 --reuse runs/recon --stages train --no-progress)
python tools/reproduce_table1.py "${common[@]}" --variants ss-wo
python tools/reproduce_table1.py "${common[@]}" --variants mlp-wo mlp-w
python tools/reproduce_table1.py "${common[@]}"
