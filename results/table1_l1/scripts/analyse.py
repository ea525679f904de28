"""results/table1_l1: CNN+MLP w/ trained with an L1 command loss (seeds 0 and 1, 300 epochs)
against the MSE recipe's seeds 0 and 1, paired, at Table I's 11 x 5 (eval seed 0), judged by
the rule of README.md; failure classes (half-closes) of both; validation at positions 0-4.

    python results/table1_l1/scripts/analyse.py   # writes analysis.{md,json}
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[3]
HERE = ROOT / "results" / "table1_l1"
SEEDS = (0, 1)
HELPS, HURTS = 0.10, -0.10  # README.md: paired mean gain of at least +-10 points
POSITIONS = ("-0.5", "0", "0.5", "1", "1.5", "2", "2.5", "3", "3.5", "4", "4.5")
MSE_300 = [0.909, 0.382, 0.418, 0.855, 0.891, 0.600, 0.727, 0.545]  # seeds 0-7 (README.md)


def _summary(model: dict) -> dict:
    rates = [model["positions"][p]["success_rate"] for p in sorted(model["positions"], key=float)]
    return {
        "total": model["total"],
        "rates": rates,
        "lowest": min(rates),
        "goal": model["total"] >= 0.9 and min(rates) >= 0.6,
    }


def main() -> None:
    l1 = json.loads((HERE / "table1" / "success.json").read_text())["models"]
    mse = json.loads((HERE / "mse_seed0" / "success.json").read_text())["models"]
    stored = json.loads((ROOT / "results/table1_recon/success.json").read_text())["models"]
    rows = {}
    for s in SEEDS:
        rows[f"l1-s{s}"] = _summary(l1[f"results/table1_l1/models/mlp-w-l1-s{s}.pt"])
        rows[f"mse-s{s}"] = _summary(mse[f"results/table1_recon/models/mlp-w-s{s}.pt"])
        rows[f"mse-s{s}"]["stored_total"] = stored[
            f"results/table1_recon/runs/mlp-w-s{s}/average.pt"
        ]["total"]
    gains = [rows[f"l1-s{s}"]["total"] - rows[f"mse-s{s}"]["total"] for s in SEEDS]
    mean_gain = float(np.mean(gains))
    verdict = "help" if mean_gain >= HELPS else "hurt" if mean_gain <= HURTS else "no effect shown"
    validation = None
    sel = HERE / "validation" / "selection.json"
    if sel.exists():
        validation = {r["path"]: r["lifted"] for r in json.loads(sel.read_text())["ranking"]}
    classes = json.loads((HERE / "failure_classes.json").read_text())
    out = {
        "rows": rows,
        "paired_gains": gains,
        "mean_gain": mean_gain,
        "verdict": verdict,
        "mse_recipe_300_epochs_seeds_0_7": MSE_300,
        "validation_lifted_of_25": validation,
        "failure_classes": classes,
    }
    (HERE / "analysis.json").write_text(json.dumps(out, indent=1) + "\n")
    text = _markdown(out)
    (HERE / "analysis.md").write_text(text)
    print(text)


def _markdown(out: dict) -> str:
    lines = [
        "# L1 against MSE command loss, CNN+MLP w/, 300 epochs (results/table1_l1)",
        "",
        "Table I's 11 x 5, eval seed 0; each checkpoint the average of five kept epochs",
        "",
        "| run | " + " | ".join(POSITIONS) + " | total | lowest | goal |",
        "|---|" + "---|" * (len(POSITIONS) + 3),
    ]
    for name, r in out["rows"].items():
        rates = " | ".join(f"{100 * v:.0f}" for v in r["rates"])
        lines.append(
            f"| {name} | {rates} | **{100 * r['total']:.1f}** | {100 * r['lowest']:.0f} | "
            f"{'yes' if r['goal'] else 'no'} |"
        )
    lines += [
        "",
        "Paired gain, L1 minus MSE (the pre-registered comparison): "
        + ", ".join(
            f"seed {s} {100 * g:+.1f}" for s, g in zip(SEEDS, out["paired_gains"], strict=True)
        )
        + f"; mean {100 * out['mean_gain']:+.1f} points: **{out['verdict']}**.",
        "",
        "The MSE rows were re-run here at seed 0 (stored: "
        + ", ".join(
            f"{k} {100 * r['stored_total']:.1f}" for k, r in out["rows"].items() if "mse" in k
        )
        + "). The MSE recipe over seeds 0-7 at 300 epochs: "
        + ", ".join(f"{100 * v:.1f}" for v in out["mse_recipe_300_epochs_seeds_0_7"])
        + f" (mean {100 * np.mean(out['mse_recipe_300_epochs_seeds_0_7']):.1f}).",
    ]
    if out["validation_lifted_of_25"]:
        lines += [
            "",
            "Validation (positions 0-4 x 5, seed 1000), lifted of 25: "
            + ", ".join(f"`{k}` {v}" for k, v in out["validation_lifted_of_25"].items()),
        ]
    lines += ["", "Failure classes (`tools/failure_classes.py`):", ""]
    for name, counts in out["failure_classes"].items():
        lines.append(f"- {name}: " + ", ".join(f"{k} {v}" for k, v in sorted(counts.items())))
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
