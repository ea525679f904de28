"""results/table1_long: CNN+MLP w/ seeds 4 and 5 at 300, 450 and 600 epochs (tail averages of
the last five kept checkpoints), Table I's 11 x 5 at eval seed 0, paired by seed, against the
pre-registered bands (README.md), with the validation at positions 0-4 and the MSE beside.

    python results/table1_long/scripts/analyse.py   # writes analysis.{md,json}, progression.png
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[3]
HERE = ROOT / "results" / "table1_long"
SEEDS = (4, 5)
EPOCHS = (300, 450, 600)
TRAINING = ("0", "1", "2", "3", "4")
HELD_OUT = ("-0.5", "0.5", "1.5", "2.5", "3.5", "4.5")
BAND = 0.10  # README.md: a paired mean gain of at least 10 points counts


def checkpoint(seed: int, epochs: int) -> str:
    """The path each row was evaluated under (its key in success.json / selection.json)."""
    if epochs == 300:
        return f"results/table1_select/models/mlp-w-s{seed}.pt"
    return f"results/table1_long/models/mlp-w-s{seed}-e{epochs}.pt"


def table_rows() -> dict[tuple[int, int], dict]:
    """(seed, epochs) -> Table I row: per-position rates, total, training five, held-out six."""
    sources = {
        300: ROOT / "results" / "table1_select" / "success.json",
        450: HERE / "table1" / "success.json",
        600: HERE / "table1" / "success.json",
    }
    rows = {}
    for epochs, table in sources.items():
        models = json.loads(table.read_text())["models"]
        for seed in SEEDS:
            if epochs == 300:  # evaluated there under its run's average.pt
                key = f"results/table1_select/runs/mlp-w-s{seed}/average.pt"
            else:
                key = checkpoint(seed, epochs)
            model = models[key]
            rates = {p: v["success_rate"] for p, v in model["positions"].items()}
            rows[(seed, epochs)] = {
                "rates": rates,
                "total": model["total"],
                "training": float(np.mean([rates[p] for p in TRAINING])),
                "held_out": float(np.mean([rates[p] for p in HELD_OUT])),
                "lowest": min(rates.values()),
                "goal": model["total"] >= 0.9 and min(rates.values()) >= 0.6,
                "source": str(table.relative_to(ROOT)),
            }
    return rows


def eval3_rows() -> dict[tuple[int, int], dict]:
    """(seed, epochs) -> the same summary at evaluation seed 3 (300 and 600 epochs only; added
    after the seed-0 rows were seen: README.md, deviations)."""
    models = json.loads((HERE / "table1_eval3" / "success.json").read_text())["models"]
    rows = {}
    for seed in SEEDS:
        for epochs in (300, 600):
            model = models[checkpoint(seed, epochs)]
            rates = {p: v["success_rate"] for p, v in model["positions"].items()}
            rows[(seed, epochs)] = {
                "rates": rates,
                "total": model["total"],
                "held_out": float(np.mean([rates[p] for p in HELD_OUT])),
                "lowest": min(rates.values()),
                "goal": model["total"] >= 0.9 and min(rates.values()) >= 0.6,
            }
    return rows


def validation() -> dict[tuple[int, int], int]:
    """(seed, epochs) -> objects lifted of 25 at positions 0-4, perturbation seed 1000."""
    out = {}
    for seed in SEEDS:
        sel = json.loads((HERE / "validation" / f"mlp-w-s{seed}" / "selection.json").read_text())
        by_path = {r["path"]: r["lifted"] for r in sel["ranking"]}
        for epochs in EPOCHS:
            out[(seed, epochs)] = by_path[checkpoint(seed, epochs)]
    return out


def val_mse() -> dict[tuple[int, int], float]:
    """(seed, epochs) -> mean validation MSE over the five epochs the average is made of."""
    out = {}
    for seed in SEEDS:
        with open(HERE / "training" / f"mlp-w-s{seed}" / "log.csv") as f:
            log = {int(r["epoch"]) + 1: float(r["val_loss"]) for r in csv.DictReader(f)}
        for epochs in EPOCHS:
            out[(seed, epochs)] = float(
                np.mean([log[e] for e in range(epochs - 40, epochs + 1, 10)])
            )
    return out


def addendum_800(rows: dict, positions: list[str]) -> dict | None:
    """The addendum (README.md): the average of epochs 760-800 at eval seed 0 and its
    validation, paired against 600 with the same bands; None until it has run."""
    table = HERE / "table1_e800" / "success.json"
    if not table.exists():
        return None
    models = json.loads(table.read_text())["models"]
    md = ["Addendum, 800 epochs (average of 760-800; eval seed 0; used for no choice):", ""]
    md += ["| seed | epochs | " + " | ".join(positions) + " | total | held-out six | lowest |"]
    md += ["|---" * (len(positions) + 5) + "|"]
    out = {"rows": {}, "validation_lifted": {}, "gain_800_vs_600": {}}
    for seed in SEEDS:
        model = models[f"results/table1_long/models/mlp-w-s{seed}-e800.pt"]
        rates = {p: v["success_rate"] for p, v in model["positions"].items()}
        row = {
            "rates": rates,
            "total": model["total"],
            "held_out": float(np.mean([rates[p] for p in HELD_OUT])),
            "lowest": min(rates.values()),
            "goal": model["total"] >= 0.9 and min(rates.values()) >= 0.6,
        }
        sel = HERE / "validation_e800" / f"mlp-w-s{seed}" / "selection.json"
        ranking = json.loads(sel.read_text())["ranking"]
        lifted = next(r["lifted"] for r in ranking if r["path"].endswith(f"s{seed}-e800.pt"))
        out["rows"][f"s{seed}-e800"] = row
        out["validation_lifted"][f"s{seed}-e800"] = lifted
        out["gain_800_vs_600"][f"s{seed}"] = row["total"] - rows[(seed, 600)]["total"]
        for e, r in ((600, rows[(seed, 600)]), (800, row)):
            cells = " | ".join(f"{100 * r['rates'][p]:.0f}" for p in positions)
            md += [
                f"| {seed} | {e} | {cells} | {100 * r['total']:.1f} | "
                f"{100 * r['held_out']:.1f} | {100 * r['lowest']:.0f} |"
            ]
    mean = float(np.mean(list(out["gain_800_vs_600"].values())))
    out["mean_gain"] = mean
    md += [""]
    md += [
        f"- seed {s}: {100 * out['gain_800_vs_600'][f's{s}']:+.1f} points; validation "
        f"{out['validation_lifted'][f's{s}-e800']} of 25"
        for s in SEEDS
    ]
    md += [f"- mean: {100 * mean:+.1f} points, 800 against 600: {verdict(mean)}", ""]
    out["md"] = md
    return out


def verdict(gain: float) -> str:
    if gain >= BAND:
        return "longer training helps (>= +10 points)"
    if gain <= -BAND:
        return "longer training hurts (<= -10 points)"
    return "no effect shown (within +-10 points)"


def main() -> None:
    rows, lifted, mse = table_rows(), validation(), val_mse()
    gains = {s: rows[(s, 600)]["total"] - rows[(s, 300)]["total"] for s in SEEDS}
    held = {s: rows[(s, 600)]["held_out"] - rows[(s, 300)]["held_out"] for s in SEEDS}
    mean_gain = float(np.mean(list(gains.values())))
    positions = list(rows[(SEEDS[0], 300)]["rates"])
    pct = lambda v: f"{100 * v:.1f}"  # noqa: E731

    md = ["# CNN+MLP w/ at 300, 450 and 600 epochs (results/table1_long)", ""]
    md += ["Table I's 11 x 5, eval seed 0; each checkpoint the average of the last five kept", ""]
    md += ["| seed | epochs | " + " | ".join(positions) + " | total | held-out six | lowest |"]
    md += ["|---" * (len(positions) + 5) + "|"]
    for s in SEEDS:
        for e in EPOCHS:
            r = rows[(s, e)]
            cells = " | ".join(f"{100 * r['rates'][p]:.0f}" for p in positions)
            md += [
                f"| {s} | {e} | {cells} | {pct(r['total'])} | {pct(r['held_out'])} | "
                f"{100 * r['lowest']:.0f} |"
            ]
    md += [
        "",
        "| seed | epochs | validation lifted of 25 | val MSE (averaged epochs) | goal met |",
    ]
    md += ["|---|---|---|---|---|"]
    for s in SEEDS:
        for e in EPOCHS:
            md += [
                f"| {s} | {e} | {lifted[(s, e)]} | {mse[(s, e)]:.5f} | "
                f"{'yes' if rows[(s, e)]['goal'] else 'no'} |"
            ]
    md += ["", "Paired gain, 600 against 300 epochs (the pre-registered comparison):", ""]
    for s in SEEDS:
        md += [f"- seed {s}: {100 * gains[s]:+.1f} points (held-out six {100 * held[s]:+.1f})"]
    md += [f"- mean: {100 * mean_gain:+.1f} points: {verdict(mean_gain)}", ""]
    second = eval3_rows()
    md += ["Second draw (eval seed 3, added after the above was seen; used for no choice):", ""]
    md += ["| seed | epochs | " + " | ".join(positions) + " | total | held-out six | lowest |"]
    md += ["|---" * (len(positions) + 5) + "|"]
    for s in SEEDS:
        for e in (300, 600):
            r = second[(s, e)]
            cells = " | ".join(f"{100 * r['rates'][p]:.0f}" for p in positions)
            md += [
                f"| {s} | {e} | {cells} | {pct(r['total'])} | {pct(r['held_out'])} | "
                f"{100 * r['lowest']:.0f} |"
            ]
    gains3 = {s: second[(s, 600)]["total"] - second[(s, 300)]["total"] for s in SEEDS}
    md += [""]
    md += [f"- seed {s}: {100 * gains3[s]:+.1f} points at eval seed 3" for s in SEEDS]
    md += [f"- mean: {100 * float(np.mean(list(gains3.values()))):+.1f} points", ""]
    addendum = addendum_800(rows, positions)
    if addendum:
        md += addendum["md"]
    (HERE / "analysis.md").write_text("\n".join(md))

    payload = {
        "rows": {f"s{s}-e{e}": rows[(s, e)] for s in SEEDS for e in EPOCHS},
        "validation_lifted": {f"s{s}-e{e}": lifted[(s, e)] for s in SEEDS for e in EPOCHS},
        "val_mse": {f"s{s}-e{e}": mse[(s, e)] for s in SEEDS for e in EPOCHS},
        "gain_600_vs_300": {f"s{s}": gains[s] for s in SEEDS},
        "held_out_gain_600_vs_300": {f"s{s}": held[s] for s in SEEDS},
        "mean_gain": mean_gain,
        "verdict": verdict(mean_gain),
        "eval_seed_3": {f"s{s}-e{e}": second[(s, e)] for s in SEEDS for e in (300, 600)},
        "gain_600_vs_300_eval_seed_3": {f"s{s}": gains3[s] for s in SEEDS},
    }
    if addendum:
        payload["addendum_800"] = {k: v for k, v in addendum.items() if k != "md"}
    (HERE / "analysis.json").write_text(json.dumps(payload, indent=1))

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(9, 3.6), sharey=True)
    for s, colour in zip(SEEDS, ("C0", "C1"), strict=True):
        axes[0].plot(EPOCHS, [100 * rows[(s, e)]["total"] for e in EPOCHS], "o-", c=colour,
                     label=f"seed {s}, 11 x 5")  # fmt: skip
        axes[0].plot(EPOCHS, [100 * rows[(s, e)]["held_out"] for e in EPOCHS], "s--", c=colour,
                     alpha=0.6, label=f"seed {s}, held-out six")  # fmt: skip
        axes[1].plot(EPOCHS, [4 * lifted[(s, e)] for e in EPOCHS], "o-", c=colour,
                     label=f"seed {s}")  # fmt: skip
    axes[0].axhline(90, c="grey", lw=0.8, ls=":")
    axes[0].set(xlabel="epochs", ylabel="success [%]", title="Table I (eval seed 0)", xticks=EPOCHS)
    axes[1].set(xlabel="epochs", title="validation, positions 0-4 (seed 1000)", xticks=EPOCHS)
    axes[0].legend(fontsize=7)
    axes[1].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(HERE / "progression.png", dpi=120)
    print("\n".join(md))


if __name__ == "__main__":
    main()
