#!/usr/bin/env bash
# results/image_noise round 2 (reconstruction): evaluate at seeds 3 and 0, keypoints, failure classes.
cd /work/main && source .venv/bin/activate && export MUJOCO_GL=egl
while [ ! -f runs/recon/runs/ss-w-s0/done.json ] || [ ! -f runs/recon/runs/ss-w-s1/done.json ]; do sleep 20; done
echo "[$(date -u +%T)] round 2 trained"
common=(--data runs/table1_flow/data --config results/image_noise/train_reconstruction.toml
        --checkpoint average --seeds 0 1 --train-minutes 0 70 --reuse runs/recon --variants ss-w
        --no-progress --workers 2)
for seed in 3 0; do
  python tools/reproduce_table1.py --out results/image_noise/recon_eval_seed$seed "${common[@]}" --eval-seed $seed --stages train eval
done
python tools/reproduce_table1.py --out results/image_noise/recon_eval_seed0 "${common[@]}" --stages report
rm -rf results/image_noise/recon_eval_seed0/models
for s in 0 1; do
  cp results/image_noise/recon_eval_seed0/runs/ss-w-s$s/average.pt results/image_noise/models/ss-w-recon-s$s.pt
  python tools/keypoints.py --policy results/image_noise/models/ss-w-recon-s$s.pt --data runs/table1_flow/data --out results/image_noise/keypoints/ss-w-recon-s$s
  d=results/image_noise/training/reconstruction/ss-w-s$s; mkdir -p $d
  cp runs/recon/runs/ss-w-s$s/{config.json,done.json,log.csv,train.log,loss.png} $d/
done
cp runs/recon/manifest.json results/image_noise/training/manifest_reconstruction.json
python tools/feature_jitter.py results/image_noise/recon_eval_seed0 --runs ss-w-s0 ss-w-s1 --json results/image_noise/recon_eval_seed0/feature_jitter.json
python tools/failure_classes.py results/image_noise/recon_eval_seed0/rollouts/ss-w-s0 results/image_noise/recon_eval_seed0/rollouts/ss-w-s1 --json results/image_noise/failure_classes/reconstruction_seed0.json
echo "[$(date -u +%T)] round 2 evaluated"
