#!/usr/bin/env bash
# results/table1_recon: the reach error of every evaluated run (after scripts/eval.sh).
cd /work/main && source .venv/bin/activate && export MUJOCO_GL=egl
R=results/table1_recon
runs=(); for r in mlp-wo mlp-w ss-wo ss-w; do for s in 0 1; do runs+=($R/rollouts/$r-s$s); done; done
python tools/reach_error.py "${runs[@]}" --out $R/reach_error/table1_recon
