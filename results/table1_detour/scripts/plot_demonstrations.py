"""Top view of the follower's hand in every demonstration of a collection, detoured ones drawn
solid and straight ones dashed, one colour per object position (``demonstrations.png``).

    python results/table1_detour/scripts/plot_demonstrations.py runs/table1_detour/data \
        results/table1_detour/demonstrations.png
"""

from __future__ import annotations

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from bilateral.storage import list_episodes, read_episode  # noqa: E402
from robot_model.dynamics import ArmDynamics  # noqa: E402
from sim.scene import GRID_CENTER, GRID_SPACING  # noqa: E402


def main(data: Path, out: Path) -> int:
    dyn = ArmDynamics()
    fig, (top, lateral) = plt.subplots(1, 2, figsize=(11, 4.2))
    colours = plt.get_cmap("viridis")
    for path in list_episodes(data / "episodes"):
        ep = read_episode(path)
        p = float(ep.attrs["object_position"])
        detour = float(ep.attrs.get("detour_m", 0.0))
        keep = ep.time < 4.0  # approach and descent
        xyz = np.array([dyn.tcp_pose(q).translation.copy() for q in ep.theta[keep][::10, 1]])
        grid = xyz[:, 1] / GRID_SPACING + GRID_CENTER
        style = dict(color=colours(p / 4.0), lw=1.2, ls="-" if detour else "--")
        top.plot(grid, xyz[:, 0], **style)
        lateral.plot(ep.time[keep][::10], grid, **style)
    for p in range(5):
        top.plot(p, 0.30, "s", color=colours(p / 4.0), ms=8)
    top.set_xlabel("lateral hand position [grid units]")
    top.set_ylabel("forward hand position x [m]")
    top.set_title("follower hand, first 4 s (solid: detoured, dashed: straight)")
    lateral.set_xlabel("time [s]")
    lateral.set_ylabel("lateral hand position [grid units]")
    lateral.set_title("lateral position over time")
    for ax in (top, lateral):
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    return 0


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1]), Path(sys.argv[2])))
