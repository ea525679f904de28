"""Collect the study's evaluations (runs/chunked) into results/chunked: success tables per
part, the goal checks, the wall times, a plot, and the small files of every evaluation.

    .venv/bin/python results/chunked/scripts/summarise.py [--runs runs/chunked]
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parents[1]

PARTS = {
    "A": ("demo scale, cpu preset, noise before normalisation (as registered)", r"demo-mlp-w-s\d"),
    "A'": ("demo scale, cpu preset, noise after normalisation", r"demo-norm-mlp-w-s\d"),
    "B, CNN+MLP": ("Table I scale, table preset, image tokens", r"table-mlp-w-s\d"),
    "B, spatial softmax": ("Table I scale, table preset, image tokens", r"table-ss-w-s\d"),
    "C": ("Table I scale, CNN+MLP, image fused into the state token only", r"table-mlp-wo-s\d"),
    "D": ("demo scale, the demo's LSTM (cpu preset, 150 epochs, best)", r"demo-lstm-mlp-w-s\d"),
    "G": (
        "Table I scale, spatial softmax at 40 epochs (twice the table preset)",
        r"table-ss-w-e40-s\d",
    ),
}


def wall_times(log: Path) -> dict[str, float]:
    times = {}
    for path in sorted(log.parent.glob("run*.log")):
        for m in re.finditer(r"^(\S+) train wall ([\d.]+) s", path.read_text(), re.M):
            times[m.group(1)] = float(m.group(2))
    return times


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=Path, default=Path("runs/chunked"))
    args = parser.parse_args()
    times = wall_times(args.runs / "run.log")
    rows, summary = [], {"parts": {}, "train_wall_s": times}
    evals = sorted((args.runs / "eval").glob("*-e[0-9]"))
    for part, (title, pattern) in PARTS.items():
        cells = []
        for ev in evals:
            name, eval_seed = ev.name.rsplit("-e", 1)
            if not re.fullmatch(pattern, name) or not (ev / "success.json").exists():
                continue
            table = json.loads((ev / "success.json").read_text())
            (model,) = table["models"].values()
            per = {k: 100 * v["success_rate"] for k, v in model["positions"].items()}
            cells.append(
                {
                    "model": name,
                    "eval_seed": int(eval_seed),
                    "trials": table["trials"],
                    "total": 100 * model["total"],
                    "min_position": min(per.values()),
                    "per_position": per,
                    "train_wall_s": times.get(name),
                }
            )
            keep = HERE / "eval" / ev.name
            keep.mkdir(parents=True, exist_ok=True)
            for f in ("success.json", "success.md", "success.csv", "success.png"):
                shutil.copy2(ev / f, keep / f)
            rollouts = keep / "rollouts"
            rollouts.mkdir(exist_ok=True)
            for f in (ev / "rollouts" / "model0").glob("*.json"):
                shutil.copy2(f, rollouts / f.name)
        summary["parts"][part] = {"title": title, "cells": cells}
        if cells:
            totals = [c["total"] for c in cells]
            rows.append(f"\n### {part}: {title}\n")
            positions = list(cells[0]["per_position"])
            rows.append("| model | eval seed | " + " | ".join(positions) + " | total | train [s] |")
            rows.append("|---" * (len(positions) + 4) + "|")
            for c in cells:
                t = f"{c['train_wall_s']:.0f}" if c["train_wall_s"] else "-"
                rows.append(
                    f"| {c['model']} | {c['eval_seed']} | "
                    + " | ".join(f"{v:.0f}" for v in c["per_position"].values())
                    + f" | {c['total']:.1f} | {t} |"
                )
            lowest = min(c["min_position"] for c in cells)
            rows.append(
                f"\nMean {np.mean(totals):.1f} %, range {min(totals):.1f}-{max(totals):.1f} % "
                f"over {len(cells)} evaluation(s); lowest position {lowest:.0f} %."
            )
    validation = []
    for v in sorted((args.runs / "validation").glob("*")):
        table = json.loads((v / "success.json").read_text())
        (model,) = table["models"].values()
        validation.append({"model": v.name, "total": 100 * model["total"]})
        keep = HERE / "validation" / v.name
        keep.mkdir(parents=True, exist_ok=True)
        shutil.copy2(v / "success.json", keep / "success.json")
        shutil.copy2(v / "success.md", keep / "success.md")
    summary["validation"] = validation
    (HERE / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    (HERE / "summary.md").write_text(
        "# The chunked-transformer study: every counted evaluation\n\n"
        "Success [%] (object lifted) per position; `train [s]`: `/usr/bin/time` of the "
        "training. Written by `scripts/summarise.py`.\n" + "\n".join(rows) + "\n"
    )
    _plot(summary, HERE / "success.png")
    print((HERE / "summary.md").read_text())
    return 0


def _plot(summary: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4))
    for part, data in summary["parts"].items():
        for c in data["cells"]:
            xs = [float(p) for p in c["per_position"]]
            label = f"{part} {c['model']} e{c['eval_seed']} ({c['total']:.0f} %)"
            ax.plot(xs, list(c["per_position"].values()), marker="o", alpha=0.6, label=label)
    ax.set_xlabel("object position (grid units)")
    ax.set_ylabel("lifted [%]")
    ax.set_ylim(-5, 105)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=6, ncol=2, loc="lower left")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    raise SystemExit(main())
