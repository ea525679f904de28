"""results/ensemble/row_end: the follower's base yaw theta_0 [rad] when the gripper closes (the
first step 0.3 rad below its widest opening), in the 25 demonstrations per position and in the
row-end rollouts (their .npz: follower features and predicted commands at 50 Hz), and the
demonstrations' straight line extrapolated to 4.5. Needs runs/table1_flow/data and the .npz
files that scripts/run.sh writes (not committed).

    python results/ensemble/row_end/scripts/yaw_at_close.py
"""

import json
import re
from pathlib import Path

import h5py
import numpy as np

ROOT = Path(__file__).resolve().parents[4]
DATA = ROOT / "runs/table1_flow/data"
HERE = ROOT / "results/ensemble/row_end"
ROLLOUTS = {
    "spatial softmax, ensemble of s0-s2": "ss/rollouts/model0",
    "spatial softmax s0": "more/rollouts/model1",
    "spatial softmax s1": "ss/rollouts/model1",
    "spatial softmax s2": "more/rollouts/model2",
    "CNN+MLP w/ s0": "more/rollouts/model0",
    "CNN+MLP w/, ensemble of the eight 300-epoch seeds": "mlp8/rollouts/model0",
}


def yaw_at_close(theta0: np.ndarray, gripper: np.ndarray) -> float:
    widest = int(np.argmax(gripper[: len(gripper) // 2 + 100]))
    below = np.nonzero(gripper[widest:] < gripper[widest] - 0.3)[0]
    return float(theta0[widest + below[0]] if len(below) else theta0[-1])


def main() -> None:
    demos: dict[float, list[float]] = {}
    for episode in json.loads((DATA / "summary.json").read_text())["episodes"]:
        with h5py.File(DATA / episode["file"]) as h5:
            theta = h5["joints/follower/theta"][:]
        demos.setdefault(episode["position"], []).append(yaw_at_close(theta[:, 0], theta[:, 7]))
    positions = sorted(demos)
    means = [np.mean(demos[p]) for p in positions]
    slope, intercept = np.polyfit(positions, means, 1)
    print("| source | 3.5 | 4 | 4.5 |")
    print("|---|---|---|---|")
    line = [slope * p + intercept for p in (3.5, 4.0, 4.5)]
    print("| demonstrations (0-4), their line | " + " | ".join(f"{v:.3f}" for v in line) + " |")
    for name, folder in ROLLOUTS.items():
        per: dict[float, list[float]] = {}
        for npz in sorted((HERE / folder).glob("*.npz")):
            position = float(re.search(r"p([+-][0-9.]+)_t", npz.name).group(1))
            with np.load(npz) as z:
                per.setdefault(position, []).append(
                    yaw_at_close(z["features"][:, 0], z["features"][:, 7])
                )
        print(f"| {name} | " + " | ".join(f"{np.mean(per[p]):.3f}" for p in (3.5, 4.0, 4.5)) + " |")
    print()
    print(
        "demonstrations at the close, mean per position: "
        + ", ".join(f"{p:g}: {m:.3f}" for p, m in zip(positions, means, strict=True))
        + f"; line {slope:.4f} rad per grid unit"
    )


if __name__ == "__main__":
    main()
