"""Why CNN+MLP w/ under the reconstruction loss has a small image attribution (results/table1_seeds
README): per model, over 5 of its own rollouts (trial 0 at -0.5, 1, 2, 3, 4), the attribution of
the image and of the joint inputs before the row normalisation, and how fast and how much the
image features move. The retrained runs' checkpoints are in runs/ (gitignored). Run from the
repository root; output in attribution_probe.txt.
"""

import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, ".")  # run from the repository root

from learning.attribution import DT, rollout_attribution  # noqa: E402
from learning.checkpoint import policy_from_checkpoint  # noqa: E402

torch.set_num_threads(1)
R = "results/table1_flow/supplementary_mlp_w_retrained/rollouts/model"
CASES = {  # name: (checkpoint, its rollouts)
    "flow mlp-w-s0 (Xeon)": (
        "results/table1_flow/models/mlp-w-s0.pt",
        "results/table1_flow/rollouts/mlp-w-s0",
    ),
    "flow mlp-w-s0 (retrained)": ("runs/table1_mlpw/runs/mlp-w-s0/average.pt", R + "0"),
    "flow mlp-w-s1 (retrained)": ("runs/table1_mlpw/runs/mlp-w-s1/average.pt", R + "1"),
    "recon mlp-w-s0": (
        "results/table1_recon/models/mlp-w-s0.pt",
        "results/table1_recon/rollouts/mlp-w-s0",
    ),
    "recon mlp-w-s1": (
        "results/table1_recon/models/mlp-w-s1.pt",
        "results/table1_recon/rollouts/mlp-w-s1",
    ),
    "flow ss-w-s0": (
        "results/table1_flow/models/ss-w-s0.pt",
        "results/table1_flow/rollouts/ss-w-s0",
    ),
    "recon ss-w-s0": (
        "results/table1_recon/models/ss-w-s0.pt",
        "results/table1_recon/rollouts/ss-w-s0",
    ),
}
POSITIONS = ["-0.5", "+1.0", "+2.0", "+3.0", "+4.0"]

print(
    "model | image/joint attribution | image max / row max | joint max / row max | "
    "sum |dz/dt| per step | z sd over a rollout (sum) | z spread over positions at t=0 (sum)"
)
for name, (checkpoint, rollouts) in CASES.items():
    policy, _ = policy_from_checkpoint(checkpoint)
    policy.eval()
    layers = len(policy.lstm.layers)
    total, steps, z_rate, z_sd, z_first = None, 0, 0.0, 0.0, []
    for position in POSITIONS:
        data = np.load(Path(rollouts) / f"p{position}_t0.npz")
        part, n = rollout_attribution(policy, data["features"], data["frames"])
        total = part if total is None else [a + b for a, b in zip(total, part, strict=True)]
        steps += n
        with torch.no_grad():
            z = policy.encode(torch.as_tensor(data["frames"])).numpy()
        z_rate += np.abs(np.diff(z, axis=0)).sum() / DT
        z_sd += z.std(axis=0).sum() / len(POSITIONS)
        z_first.append(z[0])
    mean = [t / steps for t in total]
    hidden = [b.max(axis=1) for b in mean[2:]]  # h and c of every layer, by their maximum
    row_max = np.maximum.reduce([mean[0].max(axis=1), mean[1].max(axis=1), *hidden])
    print(
        f"{name} | {mean[1].sum(1).mean() / mean[0].sum(1).mean():.2f} | "
        f"{(mean[1].max(1) / row_max).mean():.2f} | {(mean[0].max(1) / row_max).mean():.2f} | "
        f"{z_rate / steps:.2f} | {z_sd:.3f} | {np.stack(z_first).std(axis=0).sum():.3f}"
    )
