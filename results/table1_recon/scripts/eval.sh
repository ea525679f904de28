#!/usr/bin/env bash
# results/table1_recon (README.md there): once all eight runs are done, evaluate at seed 0
# (with attribution and the report) and at seed 3; failure classes and keypoints.
cd /work/main && source .venv/bin/activate && export MUJOCO_GL=egl
for r in mlp-wo mlp-w ss-wo ss-w; do for s in 0 1; do
  while [ ! -f runs/table1_recon/runs/$r-s$s/done.json ]; do sleep 20; done
done; done
echo "[$(date -u +%T)] all eight trained"
common=(--data runs/table1_flow/data --config results/image_noise/train_reconstruction.toml
        --checkpoint average --seeds 0 1 --train-minutes 0 70 --reuse runs/table1_recon
        --no-progress --workers 2)
python tools/reproduce_table1.py --out results/table1_recon "${common[@]}" --eval-seed 0 \
  --stages train eval attribution report
echo "[$(date -u +%T)] seed 0 evaluated"
python tools/reproduce_table1.py --out results/table1_recon/eval_seed3 "${common[@]}" --eval-seed 3 \
  --stages train eval report
rm -rf results/table1_recon/eval_seed3/models
echo "[$(date -u +%T)] seed 3 evaluated"
R=results/table1_recon
python tools/failure_classes.py $R/rollouts/* --json $R/failure_classes.json
mkdir -p $R/keypoints
for s in 0 1; do for v in ss-wo ss-w; do
  python tools/keypoints.py --policy $R/runs/$v-s$s/average.pt --data runs/table1_flow/data --out $R/keypoints/$v-s$s
done; done
mkdir -p $R/training
for r in mlp-wo mlp-w ss-wo ss-w; do for s in 0 1; do
  d=$R/training/$r-s$s; mkdir -p $d
  cp runs/table1_recon/runs/$r-s$s/{config.json,done.json,log.csv,train.log,loss.png} $d/ 2>/dev/null
done; done
cp runs/table1_recon/manifest.json $R/training/manifest_train.json
echo "[$(date -u +%T)] done"
