"""results/object_ratio: the object ratio of tools/image_reliance.py against the closed-loop
reach slope (tools/reach_error.py) of every committed checkpoint that has both, to see whether
a teacher-forced probe on the validation demonstrations tells a policy that follows the object
from one that repeats one motion. An after-the-fact look, on checkpoints whose rollouts were
already known; its threshold was then tested ahead on results/ss800_fresh.

    python tools/image_reliance.py --data runs/table1_flow/data \
        --json results/object_ratio/probe.json --policy <the checkpoints of SLOPES' folders>
    python results/object_ratio/scripts/calibrate.py    # writes calibration.{md,json,png}
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]
HERE = ROOT / "results" / "object_ratio"
sys.path.insert(0, str(ROOT))
from tools.image_reliance import OBJECT_RATIO_THRESHOLD, object_ratio  # noqa: E402

USES_IMAGE_SLOPE = 0.5  # results/ss800's bar for "follows the object"
#: The reach-error summaries that hold each checkpoint's slope, by the folder of its models/.
SLOPES = {
    "results/table1_recon": "reach_error/table1_recon.json",
    "results/table1_seeds": "reach_error/new_seeds.json",
    "results/table1_select": "reach_error/new_seeds.json",
    "results/table1_fresh600": "reach_error/table1.json",
    "results/table1_long": "reach_error/table1.json",
    "results/ss600": "reach_error/table1.json",
    "results/ss800": "reach_error/table1.json",
    "results/bf16_rounding": "reach_error/table1.json",
}


def main() -> None:
    slope = {}
    for folder, rel in SLOPES.items():
        for name, r in json.loads((ROOT / folder / rel).read_text())["summary"].items():
            slope[f"{folder}/models/{name}.pt"] = r["slope"]
    rows = []
    for result in json.loads((HERE / "probe.json").read_text()):
        s = slope.get(result["policy"])
        if s is None:  # no slope (a run whose rollouts never descend)
            continue
        rows.append({"policy": result["policy"], "slope": s, "ratio": object_ratio(result)})
    rows.sort(key=lambda r: r["slope"])
    users = [r for r in rows if r["slope"] >= USES_IMAGE_SLOPE]
    others = [r for r in rows if r["slope"] < USES_IMAGE_SLOPE]
    right = sum(
        (r["ratio"] >= OBJECT_RATIO_THRESHOLD) == (r["slope"] >= USES_IMAGE_SLOPE) for r in rows
    )
    md = ["# Object ratio (validation, teacher-forced) against the closed-loop reach slope", ""]
    md += [
        f"{len(rows)} committed checkpoints with both. Slope >= {USES_IMAGE_SLOPE} (follows the "
        f"object): {len(users)}, ratios {min(r['ratio'] for r in users):.2f}-"
        f"{max(r['ratio'] for r in users):.2f}. Below: {len(others)}, ratios "
        f"{min(r['ratio'] for r in others):.2f}-{max(r['ratio'] for r in others):.2f}. "
        f"At the threshold {OBJECT_RATIO_THRESHOLD:g}: {right} of {len(rows)} classified as "
        "the rollouts say (fitted on these same checkpoints).",
        "",
        "| checkpoint | reach slope | object ratio | probe says |",
        "|---|---|---|---|",
    ]
    for r in rows:
        says = "uses" if r["ratio"] >= OBJECT_RATIO_THRESHOLD else "ignores"
        md += [f"| {r['policy']} | {r['slope']:.2f} | {r['ratio']:.3f} | {says} |"]
    (HERE / "calibration.md").write_text("\n".join(md) + "\n")
    (HERE / "calibration.json").write_text(
        json.dumps({"threshold": OBJECT_RATIO_THRESHOLD, "right": right, "rows": rows}, indent=1)
        + "\n"
    )
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for enc, marker in (("mlp", "o"), ("ss", "s")):
        sel = [r for r in rows if Path(r["policy"]).name.startswith(enc)]
        ax.scatter(
            [r["slope"] for r in sel],
            [r["ratio"] for r in sel],
            marker=marker,
            label={"mlp": "CNN+MLP", "ss": "CNN+spatial softmax"}[enc],
        )
    ax.axhline(OBJECT_RATIO_THRESHOLD, color="k", lw=0.8, ls="--")
    ax.axvline(USES_IMAGE_SLOPE, color="0.6", lw=0.8, ls=":")
    ax.set_xlabel("closed-loop reach slope (rollouts)")
    ax.set_ylabel("object ratio (validation, 1-3 s)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(HERE / "calibration.png", dpi=110)
    print("\n".join(md))


if __name__ == "__main__":
    main()
