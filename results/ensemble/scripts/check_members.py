"""results/ensemble: check that each member checkpoint is the one behind its Table I row.

The committed ``models/*.pt`` of earlier folders are copies of the runs' ``average.pt`` written
by the tool (the Table I rollouts carry the run's file digest, not the copy's). Replaying one
stored rollout (position 2, trial 0, eval seed 0) with the committed copy must reproduce the
stored features bit for bit (rollouts are deterministic: same checkpoint, same seed).

    python results/ensemble/scripts/check_members.py   # writes results/ensemble/members.json
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch

from learning.autonomous import run_policy
from learning.checkpoint import policy_from_checkpoint

ROOT = Path(__file__).resolve().parents[3]
ROWS = {  # under results/: committed checkpoint -> its stored Table I rollouts (eval seed 0)
    "table1_recon/models/mlp-w-s0.pt": "table1_recon/rollouts/mlp-w-s0",
    "table1_recon/models/mlp-w-s1.pt": "table1_recon/rollouts/mlp-w-s1",
    "table1_seeds/models/mlp-w-s2.pt": "table1_seeds/rollouts/mlp-w-s2",
    "table1_seeds/models/mlp-w-s3.pt": "table1_seeds/rollouts/mlp-w-s3",
    "table1_select/models/mlp-w-s4.pt": "table1_select/rollouts/mlp-w-s4",
    "table1_select/models/mlp-w-s5.pt": "table1_select/rollouts/mlp-w-s5",
    "table1_fresh600/models/mlp-w-s6-e300.pt": "table1_fresh600/table1/rollouts/model0",
    "table1_fresh600/models/mlp-w-s7-e300.pt": "table1_fresh600/table1/rollouts/model1",
    "table1_long/models/mlp-w-s4-e600.pt": "table1_long/table1/rollouts/model0",
    "table1_long/models/mlp-w-s5-e600.pt": "table1_long/table1/rollouts/model1",
    "table1_fresh600/models/mlp-w-s6-e600.pt": "table1_fresh600/table1/rollouts/model2",
    "table1_fresh600/models/mlp-w-s7-e600.pt": "table1_fresh600/table1/rollouts/model3",
    "table1_recon/models/ss-w-s0.pt": "table1_recon/rollouts/ss-w-s0",
    "table1_recon/models/ss-w-s1.pt": "table1_recon/rollouts/ss-w-s1",
    "table1_seeds/models/ss-w-s2.pt": "table1_seeds/rollouts/ss-w-s2",
}


def main() -> None:
    torch.set_num_threads(1)
    out = {}
    for checkpoint, rollouts in ROWS.items():
        checkpoint, rollouts = f"results/{checkpoint}", f"results/{rollouts}"
        meta = json.loads((ROOT / rollouts / "p+2.0_t0.json").read_text())
        policy, state = policy_from_checkpoint(ROOT / checkpoint)
        result = run_policy(policy, state, meta["position"], meta["seed"])
        row = {
            "rollouts": rollouts,
            "same_outcome": result.lifted == meta["lifted"],
            "same_peak_torque": result.report["max_torque_over_clip"]
            == meta["max_torque_over_clip"],
        }
        npz = ROOT / rollouts / "p+2.0_t0.npz"
        if npz.exists():
            stored = np.load(npz)["features"]
            row["max_feature_difference"] = float(np.abs(result.features - stored).max())
        out[checkpoint] = row
        print(checkpoint, row, flush=True)
    (ROOT / "results/ensemble/members.json").write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
