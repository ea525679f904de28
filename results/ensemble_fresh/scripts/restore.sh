#!/usr/bin/env bash
# results/ensemble_fresh (README.md): on a machine without runs/ensemble_fresh, rebuild the
# finished seeds given from what is committed, so that scripts/eval.sh can pair them with
# seeds trained here: a pruned run per seed (config.json = the configuration the checkpoint
# records, which is what bilateral-train wrote there; log.csv from logs/, average.pt = models/mlp-w-sN.pt, done.json from the
# log; learning/average.py's pruned_run_average checks it). Their rollouts are not restored
# (the committed ones lack the .npz the tool's resume needs): eval.sh runs them again here.
# The checkpoint also records its dataset's digest: eval.sh pairs it only with seeds trained
# on the same data, so check it against a run trained here first. Usage: restore.sh 8 9 10 11.
set -euo pipefail
cd "$(dirname "$0")/../../.."
source .venv/bin/activate
R=runs/ensemble_fresh/runs; F=results/ensemble_fresh
for s in "$@"; do
  run=$R/mlp-w-s$s
  if [ -e $run ]; then echo "mlp-w-s$s: $run exists; left as it is"; continue; fi
  [ -f $F/models/mlp-w-s$s.pt ] && [ -f $F/logs/mlp-w-s$s.log.csv ] || {
    echo "restore.sh: error: $F/models/mlp-w-s$s.pt or $F/logs/mlp-w-s$s.log.csv missing" >&2; exit 2; }
  mkdir -p $run
  cp $F/models/mlp-w-s$s.pt $run/average.pt
  cp $F/logs/mlp-w-s$s.log.csv $run/log.csv
  python - "$run" <<'PY'
import csv, json, sys
from pathlib import Path
from learning.checkpoint import load_checkpoint
run = Path(sys.argv[1])
config = load_checkpoint(run / "average.pt")["config"]
(run / "config.json").write_text(json.dumps(config, indent=1) + "\n")
rows = list(csv.DictReader((run / "log.csv").open()))
val = [float(r["val_loss"]) for r in rows]
info = {"seconds": None, "epochs": len(rows), "last_val": val[-1], "best_val": min(val),
        "restored_from": "results/ensemble_fresh (models/, logs/)"}
(run / "done.json").write_text(json.dumps(info, indent=1) + "\n")
PY
  echo "mlp-w-s$s: restored from $F"
done
