#!/usr/bin/env bash
# Waits for round 1 (runs/image_noise ss-w), evaluates it at seeds 3 and 0, then starts round 2
# by results/image_noise/README.md's rule (mean at seed 3 >= 41.8 % -> ss-wo pixel noise, else
# ss-w feature noise).
cd /work/main && source .venv/bin/activate && export MUJOCO_GL=egl
while [ ! -f runs/image_noise/runs/ss-w-s0/done.json ] || [ ! -f runs/image_noise/runs/ss-w-s1/done.json ]; do sleep 30; done
echo "[$(date -u +%T)] round 1 trained"
common=(--data runs/table1_flow/data --config results/image_noise/train.toml --checkpoint average
        --seeds 0 1 --train-minutes 0 70 --reuse runs/image_noise --variants ss-w --no-progress
        --workers 2)
python tools/reproduce_table1.py --out results/image_noise/eval_seed3 "${common[@]}" --eval-seed 3 --stages train eval
python tools/reproduce_table1.py --out results/image_noise/eval_seed0 "${common[@]}" --eval-seed 0 --stages train eval
echo "[$(date -u +%T)] round 1 evaluated"
mean=$(python - <<'PY'
import json
d = json.load(open("results/image_noise/eval_seed3/success.json"))
t = [m["total"] for m in d["models"].values()]
print(f"{100 * sum(t) / len(t):.1f}")
PY
)
echo "[$(date -u +%T)] round 1 mean at seed 3: $mean %"
if python -c "import sys; sys.exit(0 if float('$mean') >= 41.8 else 1)"; then
  echo "[$(date -u +%T)] round 2: ss-wo with pixel noise"
  python tools/reproduce_table1.py --out runs/image_noise --data runs/table1_flow/data \
    --config results/image_noise/train.toml --checkpoint average --seeds 0 1 --parallel 2 \
    --train-minutes 0 70 --variants ss-wo --stages train --no-progress
else
  echo "[$(date -u +%T)] round 2: ss-w with feature noise"
  python tools/reproduce_table1.py --out runs/feature_noise --data runs/table1_flow/data \
    --config results/image_noise/train_feature.toml --checkpoint average --seeds 0 1 --parallel 2 \
    --train-minutes 0 70 --variants ss-w --stages train --no-progress
fi
echo "[$(date -u +%T)] round 2 trained"
