"""results/bf16_rounding: CNN+spatial softmax w/ seeds 3 and 4 trained to 300 epochs with
bfloat16's rounding in float32 (encoder_bf16_emulated), against their float32 twins of
results/ss600 (the same seeds, data and recipe otherwise; the same 11 x 5 perturbations), by
the rule fixed in README.md before any training: the paired mean gain (+-10 points), how many
runs use the image (reach slope >= 0.5), and the goal per checkpoint.

Written before any of this folder's rollouts existed (session 24).

    python results/bf16_rounding/scripts/analyse.py   # writes analysis.{md,json}
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[3]
HERE = ROOT / "results" / "bf16_rounding"
SEEDS = (3, 4)
BAND = 0.10  # README.md: a paired mean gain of at least 10 points counts
USES_IMAGE_SLOPE = 0.5
ARMS = {  # arm -> (folder, checkpoint as bilateral-eval recorded it, reach_error name)
    "float32": ("results/ss600", "results/ss600/models/ss-w-s{s}-e300.pt", "ss-w-s{s}-e300"),
    "bf16 rounding": (
        "results/bf16_rounding",
        "results/bf16_rounding/models/ss-w-s{s}-bf16r.pt",
        "ss-w-s{s}-bf16r",
    ),
}


def rows() -> dict[tuple[str, int], dict]:
    """(arm, seed) -> success per position, total, lowest, goal and reach slope."""
    out = {}
    for arm, (folder, checkpoint, reach_name) in ARMS.items():
        table = ROOT / folder / "table1" / "success.json"
        reach = ROOT / folder / "reach_error" / "table1.json"
        if not table.exists():
            continue
        models = json.loads(table.read_text())["models"]
        summary = json.loads(reach.read_text())["summary"] if reach.exists() else {}
        for s in SEEDS:
            if checkpoint.format(s=s) not in models:
                continue
            model = models[checkpoint.format(s=s)]
            rates = {p: v["success_rate"] for p, v in model["positions"].items()}
            row = {
                "rates": rates,
                "total": model["total"],
                "lowest": min(rates.values()),
                "goal": model["total"] >= 0.9 and min(rates.values()) >= 0.6,
            }
            if reach_name.format(s=s) in summary:
                row["slope"] = summary[reach_name.format(s=s)]["slope"]
            out[(arm, s)] = row
    return out


def verdict(gain: float) -> str:
    if gain >= BAND:
        return "the rounding helps (>= +10 points)"
    if gain <= -BAND:
        return "the rounding hurts (<= -10 points)"
    return "no effect shown (within +-10 points)"


def main() -> None:
    table = rows()
    if not any(arm == "bf16 rounding" for arm, _ in table):
        raise SystemExit(f"{HERE / 'table1' / 'success.json'}: the rounded runs are missing")
    positions = list(next(iter(table.values()))["rates"])
    md = ["# CNN+spatial softmax w/, 300 epochs: float32 against bf16 rounding (seeds 3, 4)", ""]
    md += ["Table I's 11 x 5, eval seed 0; each checkpoint the average of epochs 260-300.", ""]
    md += ["| encoder numerics | seed | " + " | ".join(positions) + " | total | lowest | goal "
           "| slope |", "|---" * (len(positions) + 6) + "|"]  # fmt: skip
    for (arm, s), r in sorted(table.items()):
        cells = " | ".join(f"{100 * r['rates'][p]:.0f}" for p in positions)
        slope = f"{r['slope']:.2f}" if "slope" in r else "-"
        md += [
            f"| {arm} | {s} | {cells} | {100 * r['total']:.1f} | {100 * r['lowest']:.0f} | "
            f"{'met' if r['goal'] else 'no'} | {slope} |"
        ]
    payload: dict = {"rows": {f"{arm}/s{s}": r for (arm, s), r in table.items()}}
    if all((arm, s) in table for arm in ARMS for s in SEEDS):
        gains = {s: table[("bf16 rounding", s)]["total"] - table[("float32", s)]["total"]
                 for s in SEEDS}  # fmt: skip
        mean_gain = float(np.mean(list(gains.values())))
        md += ["", "Paired gain, bf16 rounding against float32 (the pre-registered rule):", ""]
        md += [f"- seed {s}: {100 * gains[s]:+.1f} points" for s in SEEDS]
        md += [f"- mean: {100 * mean_gain:+.1f} points: {verdict(mean_gain)}"]
        payload |= {
            "gain": {f"s{s}": gains[s] for s in SEEDS},
            "mean_gain": mean_gain,
            "verdict": verdict(mean_gain),
        }
    uses = {
        arm: sum(table[(arm, s)].get("slope", 0.0) >= USES_IMAGE_SLOPE for s in SEEDS)
        for arm in ARMS
        if all((arm, s) in table for s in SEEDS)
    }
    md += ["", f"Runs that use the image (reach slope >= {USES_IMAGE_SLOPE}), of 2: {uses}"]
    payload["uses_image"] = uses
    (HERE / "analysis.md").write_text("\n".join(md) + "\n")
    (HERE / "analysis.json").write_text(json.dumps(payload, indent=1) + "\n")
    print("\n".join(md))


if __name__ == "__main__":
    main()
