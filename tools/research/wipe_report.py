"""The force task's report over several evaluations (``bilateral-eval --task wipe``): the
success-by-height table with the failure figures, and the normal force against time per height
(the mean of each height's trials), optionally with the operator's own force dotted beside.

    python tools/research/wipe_report.py --eval NAME=EVAL [NAME=EVAL ...] --out REPORT [--operator]

Writes REPORT/table.md and REPORT/force_by_height.png.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from bilateral.tasks.wipe.operator import TARGET_FORCE_N
from learning.wipe_eval import markdown_table
from robot_model import seeds
from sim.wipe import height_index


def _operator_traces(heights_m) -> dict[float, np.ndarray]:
    """The operator's normal force every 10 ticks [N] at each height [m] (its first evaluation
    trial's seed, F* = 3 N as for the policies), keyed by the height in cm."""
    from bilateral.session import BilateralSession
    from bilateral.tasks.wipe.operator import run_wipe
    from sim.scene import Scene, SceneConfig
    from sim.wipe import WipePad

    pad = WipePad()
    session = BilateralSession(scene=Scene(SceneConfig(wipe_pad=pad)))
    traces = {}
    for height in heights_m:
        result = run_wipe(
            session, pad, height, TARGET_FORCE_N, seeds.wipe_trial_seed(0, height_index(height), 0)
        )
        traces[round(height * 100, 4)] = result.forces[::10]
    return traces


def _report(args) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    args.out.mkdir(parents=True, exist_ok=True)
    runs = {}
    for item in args.eval:
        name, _, path = item.partition("=")
        if not path:
            raise SystemExit(f"wipe_report: --eval {item!r}: expected NAME=EVAL_DIR")
        runs.setdefault(name, []).append(Path(path))
    summaries = {
        p: json.loads((p / "success.json").read_text()) for ps in runs.values() for p in ps
    }
    heights = sorted({float(h) for s in summaries.values() for h in s["by_height"]})
    operator = _operator_traces([h / 100 for h in heights]) if args.operator else {}
    fig, axes = plt.subplots(1, len(runs), figsize=(5 * len(runs), 4), sharey=True, squeeze=False)
    cmap = plt.get_cmap("viridis")
    for col, (name, paths) in enumerate(runs.items()):
        ax = axes[0, col]
        rows = [json.loads(p.read_text()) for p in sorted((paths[0] / "rollouts").glob("*.json"))]
        for i, height in enumerate(heights):
            color = cmap(i / max(1, len(heights) - 1))
            traces = [np.array(r["force_n_every_10_ticks"]) for r in rows
                      if abs(r["height_m"] * 100 - height) < 1e-6]  # fmt: skip
            if traces:
                n = min(len(t) for t in traces)
                mean = np.mean([t[:n] for t in traces], axis=0)
                ax.plot(np.arange(n) * 0.02, mean, color=color, lw=0.8, label=f"{height:+.1f} cm")
            if height in operator:
                trace = operator[height]
                ax.plot(np.arange(len(trace)) * 0.02, trace, color=color, lw=0.8, ls=":",
                        label=f"operator {height:+.1f} cm" if i == 0 else None)  # fmt: skip
        ax.axhline(3.0, color="k", ls="--", lw=0.8)
        ax.set_title(f"{name} ({paths[0].name})")
        ax.set_xlabel("time [s]")
    axes[0, 0].set_ylabel("normal force on the pad [N] (mean of the trials)")
    if axes[0, -1].get_legend_handles_labels()[0]:  # an evaluation without force traces has none
        axes[0, -1].legend(fontsize=6, ncol=2)
    fig.tight_layout()
    fig.savefig(args.out / "force_by_height.png", dpi=110)
    table = markdown_table(
        {f"{name} ({p.name})": summaries[p] for name, paths in runs.items() for p in paths}
    )
    (args.out / "table.md").write_text(table)
    print(table, end="")
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="wipe_report", description=__doc__.split("\n\n")[0])
    parser.add_argument("--eval", nargs="+", required=True, metavar="NAME=EVAL_DIR",
                        help="evaluations (NAME may repeat: one plot per NAME)")  # fmt: skip
    parser.add_argument("--out", type=Path, required=True, help="report directory")
    parser.add_argument(
        "--operator",
        action="store_true",
        help="draw the operator's force at each height (dotted; its first trial's seed) beside "
        "the policies'",
    )
    return _report(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
