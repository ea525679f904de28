"""The reconstruction MSE of the mean image on the Table I frames (every 5th demonstration of
runs/table1_flow/data), at 16 x 16 and 32 x 32: the scale behind
TrainConfig.reconstruction_loss_weight = 1 (learning/config.py).

    python results/image_noise/scripts/mean_image_mse.py
"""

import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[3]))

from bilateral.storage import list_episodes, read_episode  # noqa: E402

files = list_episodes(Path("runs/table1_flow/data/episodes"))[::5]
frames = np.concatenate([read_episode(f).images for f in files])
x = torch.from_numpy(frames).permute(0, 3, 1, 2).float() / 255.0
for size in (16, 32):
    pooled = torch.nn.functional.adaptive_avg_pool2d(x, size)
    mse = float(((pooled - pooled.mean(0)) ** 2).mean())
    print(
        f"{size} x {size}: mean-image MSE {mse:.4f} over {len(frames)} frames of {len(files)} demos"
    )
