"""How the keypoints of spatial-softmax runs develop over training: for kept checkpoints, the
largest first-frame object slope (per grid unit) and the keypoints' mean within-episode motion,
on the training data (tools/keypoints.py's measures).

    python results/image_noise/scripts/keypoint_development.py OUT.json RUN_DIR [RUN_DIR ...]
"""

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[3]))

from tools.keypoints import demonstrations, encode_keypoints, keypoint_table  # noqa: E402

from learning.checkpoint import policy_from_checkpoint  # noqa: E402

EPOCHS = (10, 30, 60, 100, 200, 300)
DATA = Path("runs/table1_flow/data")

out = Path(sys.argv[1])
episodes = demonstrations(DATA)
report = {}
for run in map(Path, sys.argv[2:]):
    rows = {}
    for epoch in EPOCHS:
        path = run / f"epoch_{epoch:04d}.pt"
        if not path.exists():
            continue
        policy, _ = policy_from_checkpoint(path)
        tracks = [encode_keypoints(policy, frames) for _, _, frames in episodes]
        table = keypoint_table(tracks, [p for _, p, _ in episodes])
        rows[epoch] = {
            "largest_object_slope": max(r["object_slope"] for r in table),
            "keypoints_on_object": sum(r["object_slope"] >= 0.05 for r in table),
            "mean_motion": sum(r["motion"] for r in table) / len(table),
        }
        print(run, epoch, rows[epoch], flush=True)
    report[str(run)] = rows
out.write_text(json.dumps(report, indent=1) + "\n")
