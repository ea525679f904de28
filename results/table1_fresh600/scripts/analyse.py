"""results/table1_fresh600: CNN+MLP w/ seeds 6 and 7 trained from scratch to 600 epochs; the
tail averages of epochs 260-300 and 560-600 at Table I's 11 x 5 (eval seed 0), paired by
seed, against the pre-registered rule (README.md), with the validation at positions 0-4, and
the pooled spread of the recipe over every seed measured at 300 and at 600 epochs.

    python results/table1_fresh600/scripts/analyse.py   # writes analysis.{md,json}
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[3]
HERE = ROOT / "results" / "table1_fresh600"
SEEDS = (6, 7)
EPOCHS = (300, 600)
TRAINING = ("0", "1", "2", "3", "4")
HELD_OUT = ("-0.5", "0.5", "1.5", "2.5", "3.5", "4.5")
BAND = 0.10  # README.md: a paired mean gain of at least 10 points counts
RESCUED = 0.85  # README.md: a seed below 90 % at 300 epochs is rescued at >= 85 % at 600


def checkpoint(seed: int, epochs: int) -> str:
    return f"results/table1_fresh600/models/mlp-w-s{seed}-e{epochs}.pt"


def summarise(model: dict) -> dict:
    rates = {p: v["success_rate"] for p, v in model["positions"].items()}
    return {
        "rates": rates,
        "total": model["total"],
        "training": float(np.mean([rates[p] for p in TRAINING])),
        "held_out": float(np.mean([rates[p] for p in HELD_OUT])),
        "lowest": min(rates.values()),
        "goal": model["total"] >= 0.9 and min(rates.values()) >= 0.6,
    }


def table_rows() -> dict[tuple[int, int], dict]:
    """(seed, epochs) -> Table I row, for the checkpoints evaluated so far."""
    models = json.loads((HERE / "table1" / "success.json").read_text())["models"]
    return {
        (s, e): summarise(models[checkpoint(s, e)])
        for s in SEEDS
        for e in EPOCHS
        if checkpoint(s, e) in models
    }


def validation() -> dict[tuple[int, int], int]:
    """(seed, epochs) -> objects lifted of 25 at positions 0-4, perturbation seed 1000."""
    out = {}
    for seed in SEEDS:
        path = HERE / "validation" / f"mlp-w-s{seed}" / "selection.json"
        if not path.exists():
            continue
        by_path = {r["path"]: r["lifted"] for r in json.loads(path.read_text())["ranking"]}
        for epochs in EPOCHS:
            if checkpoint(seed, epochs) in by_path:
                out[(seed, epochs)] = by_path[checkpoint(seed, epochs)]
    return out


def val_mse() -> dict[tuple[int, int], float]:
    """(seed, epochs) -> mean validation MSE over the five epochs the average is made of."""
    out = {}
    for seed in SEEDS:
        path = HERE / "training" / f"mlp-w-s{seed}" / "log.csv"
        if not path.exists():
            path = ROOT / "runs" / "table1_fresh600" / "runs" / f"mlp-w-s{seed}" / "log.csv"
        with open(path) as f:
            log = {int(r["epoch"]) + 1: float(r["val_loss"]) for r in csv.DictReader(f)}
        for epochs in EPOCHS:
            kept = [log[e] for e in range(epochs - 40, epochs + 1, 10) if e in log]
            if len(kept) == 5:
                out[(seed, epochs)] = float(np.mean(kept))
    return out


def pooled(rows: dict) -> dict:
    """Every CNN+MLP w/ seed of the recipe measured at each schedule, each counted once."""
    earlier = json.loads((ROOT / "results" / "table1_select" / "analysis.json").read_text())
    at300 = {
        f"s{r['seed']}": {"total": r["table_total"], "lowest": r["table_lowest"],
                          "source": r["table_source"]}
        for r in earlier["models"]["mlp-w"]["seeds"]
    }  # fmt: skip
    long = json.loads((ROOT / "results" / "table1_long" / "analysis.json").read_text())
    at600 = {
        f"s{s}": {"total": long["rows"][f"s{s}-e600"]["total"],
                  "lowest": long["rows"][f"s{s}-e600"]["lowest"],
                  "source": "results/table1_long/table1/success.json"}
        for s in (4, 5)
    }  # fmt: skip
    for (s, e), r in rows.items():
        entry = {"total": r["total"], "lowest": r["lowest"], "source": "table1/success.json"}
        (at300 if e == 300 else at600)[f"s{s}"] = entry
    out = {}
    for name, group in (("300", at300), ("600", at600)):
        totals = [v["total"] for v in group.values()]
        out[name] = {
            "seeds": group,
            "mean": float(np.mean(totals)),
            "min": float(np.min(totals)),
            "max": float(np.max(totals)),
            "goal_met": sum(v["total"] >= 0.9 and v["lowest"] >= 0.6 for v in group.values()),
        }
    return out


def verdict(gain: float) -> str:
    if gain >= BAND:
        return "600 epochs help (>= +10 points)"
    if gain <= -BAND:
        return "600 epochs hurt (<= -10 points)"
    return "no effect shown (within +-10 points)"


def main() -> None:
    rows, lifted, mse = table_rows(), validation(), val_mse()
    pct = lambda v: f"{100 * v:.1f}"  # noqa: E731
    positions = list(next(iter(rows.values()))["rates"])
    md = ["# CNN+MLP w/ seeds 6 and 7, 300 and 600 epochs (results/table1_fresh600)", ""]
    md += ["Table I's 11 x 5, eval seed 0; each checkpoint the average of five kept epochs", ""]
    md += ["| seed | epochs | " + " | ".join(positions) + " | total | held-out six | lowest |"]
    md += ["|---" * (len(positions) + 5) + "|"]
    for (s, e), r in sorted(rows.items()):
        cells = " | ".join(f"{100 * r['rates'][p]:.0f}" for p in positions)
        md += [
            f"| {s} | {e} | {cells} | {pct(r['total'])} | {pct(r['held_out'])} | "
            f"{100 * r['lowest']:.0f} |"
        ]
    md += ["", "| seed | epochs | validation lifted of 25 | val MSE (averaged epochs) | goal |"]
    md += ["|---|---|---|---|---|"]
    for (s, e), r in sorted(rows.items()):
        v = lifted.get((s, e), "-")
        m = f"{mse[(s, e)]:.5f}" if (s, e) in mse else "-"
        md += [f"| {s} | {e} | {v} | {m} | {'yes' if r['goal'] else 'no'} |"]
    payload = {
        "rows": {f"s{s}-e{e}": r for (s, e), r in rows.items()},
        "validation_lifted": {f"s{s}-e{e}": v for (s, e), v in lifted.items()},
        "val_mse": {f"s{s}-e{e}": v for (s, e), v in mse.items()},
    }
    complete = all((s, e) in rows for s in SEEDS for e in EPOCHS)
    if complete:
        gains = {s: rows[(s, 600)]["total"] - rows[(s, 300)]["total"] for s in SEEDS}
        mean_gain = float(np.mean(list(gains.values())))
        weak = [s for s in SEEDS if rows[(s, 300)]["total"] < 0.9]
        rescued = None if not weak else all(rows[(s, 600)]["total"] >= RESCUED for s in weak)
        md += ["", "Paired gain, 600 against 300 epochs (the pre-registered comparison):", ""]
        md += [f"- seed {s}: {100 * gains[s]:+.1f} points" for s in SEEDS]
        md += [f"- mean: {100 * mean_gain:+.1f} points: {verdict(mean_gain)}"]
        md += [
            "- weak seeds (< 90 % at 300): "
            + (", ".join(map(str, weak)) if weak else "none (the question stays open)")
            + ("" if rescued is None else f"; rescued (>= 85 % at 600): {rescued}")
        ]
        payload |= {
            "gain_600_vs_300": {f"s{s}": gains[s] for s in SEEDS},
            "mean_gain": mean_gain,
            "verdict": verdict(mean_gain),
            "weak_seeds": weak,
            "rescued": rescued,
        }
    spread = pooled(rows)
    payload["pooled"] = spread
    md += ["", "Pooled over every CNN+MLP w/ seed of the recipe at each schedule:", ""]
    md += ["| schedule | seeds: total (lowest position) | mean | range | goal met |"]
    md += ["|---|---|---|---|---|"]
    for name, g in spread.items():
        cells = ", ".join(
            f"{k} {pct(v['total'])} ({100 * v['lowest']:.0f})"
            for k, v in sorted(g["seeds"].items(), key=lambda kv: int(kv[0][1:]))
        )
        md += [
            f"| {name} epochs | {cells} | {pct(g['mean'])} | {pct(g['min'])}-{pct(g['max'])} | "
            f"{g['goal_met']} of {len(g['seeds'])} |"
        ]
    (HERE / "analysis.md").write_text("\n".join(md) + "\n")
    (HERE / "analysis.json").write_text(json.dumps(payload, indent=1) + "\n")
    print("\n".join(md))


if __name__ == "__main__":
    main()
