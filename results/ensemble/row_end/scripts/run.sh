#!/usr/bin/env bash
# results/ensemble/row_end (README.md there): why spatial softmax fails at 4.5, the one position
# beyond the demonstrated row. Rollouts at 3.5, 4 and 4.5 x 5 with Table I's evaluation seed 0
# (the same trials as the table's), the reach error of each, and the keypoints of the three
# spatial-softmax members on the start frame at the 11 positions.
set -euo pipefail
cd "$(dirname "$0")/../../../.."
source .venv/bin/activate && export MUJOCO_GL=egl
D=results/ensemble/row_end
bilateral-eval --policy results/ensemble/ensembles/ss-w-e300-x3.toml \
  results/table1_recon/models/ss-w-s1.pt --positions 3.5 4 4.5 --trials 5 --seed 0 \
  --workers 1 --no-progress --resume --out $D/ss
bilateral-eval --policy results/table1_recon/models/mlp-w-s0.pt \
  results/table1_recon/models/ss-w-s0.pt results/table1_seeds/models/ss-w-s2.pt \
  --positions 3.5 4 4.5 --trials 5 --seed 0 --workers 1 --no-progress --resume --out $D/more
bilateral-eval --policy results/ensemble/ensembles/mlp-w-e300-x8.toml --positions 3.5 4 4.5 \
  --trials 5 --seed 0 --workers 1 --no-progress --resume --out $D/mlp8
python tools/reach_error.py $D/ss/rollouts/model0 $D/ss/rollouts/model1 \
  $D/more/rollouts/model0 $D/more/rollouts/model1 $D/more/rollouts/model2 $D/mlp8/rollouts/model0 \
  --out $D/reach --force
python $D/scripts/keypoints_row.py > $D/keypoints.txt
python $D/scripts/yaw_at_close.py > $D/yaw_at_close.md
