"""results/table1_select: the validation score of every candidate seed against its Table I
success (eval seed 0, 11 x 5), the seed the rule selects, and the expected success of "train K
seeds, keep the one that validates best" over every K-subset (README.md, questions 1-3).

    python results/table1_select/scripts/analyse.py   # writes analysis.{md,json}, validation.png
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[3]
sys.path.insert(0, str(ROOT))

from learning.selection import procedure_expectation  # noqa: E402

HERE = ROOT / "results" / "table1_select"
TABLES = [
    ROOT / "results" / "table1_recon" / "success.json",
    ROOT / "results" / "table1_seeds" / "success.json",
    HERE / "success.json",
]
TRAINING = ("0", "1", "2", "3", "4")
HELD_OUT = ("-0.5", "0.5", "1.5", "2.5", "3.5", "4.5")
MODELS = ("mlp-w", "ss-w", "mlp-wo", "ss-wo")
LABEL = {
    "mlp-w": "CNN+MLP w/",
    "ss-w": "spatial softmax w/",
    "mlp-wo": "CNN+MLP w/o",
    "ss-wo": "spatial softmax w/o",
}


def reported() -> dict[str, dict]:
    """Run name -> Table I success (eval seed 0): total, training six, held-out six, lowest."""
    runs = {}
    for table in TABLES:
        if not table.exists():
            continue
        for path, model in json.loads(table.read_text())["models"].items():
            name = Path(path).parent.name
            rates = {p: v["success_rate"] for p, v in model["positions"].items()}
            runs[name] = {
                "total": model["total"],
                "training": float(np.mean([rates[p] for p in TRAINING])),
                "held_out": float(np.mean([rates[p] for p in HELD_OUT])),
                "lowest": min(rates.values()),
                "source": str(table.relative_to(ROOT)),
            }
    return runs


def spearman(a: list[float], b: list[float]) -> float | None:
    """Spearman's rho with tied values given their average rank (validation scores tie)."""
    from scipy.stats import spearmanr

    if len(a) < 3 or len(set(a)) < 2 or len(set(b)) < 2:
        return None
    return float(spearmanr(a, b).statistic)


def main() -> int:
    table = reported()
    out: dict = {"models": {}}
    md = [
        "# Closed-loop validation against Table I (written by scripts/analyse.py)",
        "",
        "Validation: positions 0-4 x 5 trials, perturbation seed 1000 (`validation/<model>/`). "
        "Table I: 11 positions x 5 trials, eval seed 0 (the committed tables). Held-out six: "
        "-0.5, 0.5, 1.5, 2.5, 3.5, 4.5, where no demonstration was taken.",
        "",
    ]
    for model in MODELS:
        sel_path = HERE / "validation" / model / "selection.json"
        if not sel_path.exists():
            continue
        selection = json.loads(sel_path.read_text())
        rows = []
        for r in selection["ranking"]:
            name = Path(r["path"]).stem
            rows.append({**r, "run": name, **{f"table_{k}": v for k, v in table[name].items()}})
        by_seed = sorted(rows, key=lambda r: r["seed"])
        md += [
            f"## {LABEL[model]}",
            "",
            "| seed | validation lifted | validation placed | rank | Table I total | "
            "training positions | held-out six | lowest position |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for r in by_seed:
            mark = " **(selected)**" if r["rank"] == 1 else ""
            md.append(
                f"| {r['seed']}{mark} | {r['lifted']}/{r['rollouts']} | {r['placed']}/"
                f"{r['rollouts']} | {r['rank']} | {100 * r['table_total']:.1f} | "
                f"{100 * r['table_training']:.0f} | {100 * r['table_held_out']:.1f} | "
                f"{100 * r['table_lowest']:.0f} |"
            )
        val = [r["lifted"] for r in by_seed]
        rho_total = spearman(val, [r["table_total"] for r in by_seed])
        rho_held = spearman(val, [r["table_held_out"] for r in by_seed])
        pick = next(r for r in rows if r["rank"] == 1)
        goal = pick["table_total"] >= 0.9 and pick["table_lowest"] >= 0.6
        validation = {r["run"]: (r["lifted"], r["placed"], r["seed"]) for r in rows}
        expectations = []
        for k in range(1, len(rows) + 1):
            if k > 3:
                break
            tot = procedure_expectation(validation, {r["run"]: r["table_total"] for r in rows}, k)
            held = procedure_expectation(
                validation, {r["run"]: r["table_held_out"] for r in rows}, k
            )
            expectations.append({"k": k, "total": tot, "held_out": held})

        def fmt(x):
            return "-" if x is None else f"{x:+.2f}"

        md += [
            "",
            f"Spearman rank correlation of the validation score with Table I's total: "
            f"{fmt(rho_total)}, with the held-out six: {fmt(rho_held)} "
            f"({len(rows)} seeds; '-' below three seeds or when one side is constant).",
            f"Selected: seed {pick['seed']}, Table I **{100 * pick['table_total']:.1f} %**, "
            f"lowest position {100 * pick['table_lowest']:.0f} %, held-out six "
            f"{100 * pick['table_held_out']:.1f} %; goal (>= 90 %, every position >= 60 %) "
            f"{'met' if goal else 'missed'}.",
            "",
            "| K seeds trained | subsets | expected Table I total (min-max) | "
            "expected held-out six (min-max) |",
            "|---|---|---|---|",
        ]
        for e in expectations:
            t, h = e["total"], e["held_out"]
            md.append(
                f"| {e['k']} | {t['subsets']} | {100 * t['mean']:.1f} ({100 * t['min']:.1f}-"
                f"{100 * t['max']:.1f}) | {100 * h['mean']:.1f} ({100 * h['min']:.1f}-"
                f"{100 * h['max']:.1f}) |"
            )
        md.append("")
        out["models"][model] = {
            "seeds": by_seed,
            "spearman_total": rho_total,
            "spearman_held_out": rho_held,
            "selected_seed": pick["seed"],
            "selected_meets_goal": goal,
            "expectation": expectations,
        }
    pooled = [r for data in out["models"].values() for r in data["seeds"]]
    val = [r["lifted"] / r["rollouts"] for r in pooled]
    held = [r["table_held_out"] for r in pooled]
    total = [r["table_total"] for r in pooled]
    r_held = float(np.corrcoef(val, held)[0, 1])
    r_total = float(np.corrcoef(val, total)[0, 1])
    diff = [r["lifted"] / r["rollouts"] - r["table_training"] for r in pooled]
    # Two independent 25-rollout estimates of one success p differ by sqrt(2 p (1-p) / 25).
    expected = [np.sqrt(2 * max(v * (1 - v), 1e-9) / 25) for v in val]
    md += [
        "## Pooled over every checkpoint",
        "",
        f"Over all {len(pooled)} checkpoints (four models): Pearson r of the validation success "
        f"with Table I's held-out six {r_held:.2f}, with its total {r_total:.2f}. At the same "
        "five positions, validation (seed 1000) minus Table I (seed 0): RMS "
        f"{100 * np.sqrt(np.mean(np.square(diff))):.1f} points, against "
        f"{100 * np.sqrt(np.mean(np.square(expected))):.1f} expected from two independent "
        "25-rollout samples of the same success (binomial): "
        + (
            "the two agree as well as sampling allows."
            if np.sqrt(np.mean(np.square(diff))) <= 1.25 * np.sqrt(np.mean(np.square(expected)))
            else "they differ by more than sampling explains."
        ),
        "",
        "| checkpoint | validation [%] | Table I at positions 0-4 [%] | difference |",
        "|---|---|---|---|",
    ]
    for r, v, d in zip(pooled, val, diff, strict=True):
        md.append(
            f"| {r['run']} | {100 * v:.0f} | {100 * r['table_training']:.0f} | {100 * d:+.0f} |"
        )
    md.append("")
    out["pooled"] = {
        "pearson_held_out": r_held,
        "pearson_total": r_total,
        "rms_difference_same_positions": float(np.sqrt(np.mean(np.square(diff)))),
        "rms_expected_binomial": float(np.sqrt(np.mean(np.square(expected)))),
    }
    (HERE / "analysis.md").write_text("\n".join(md) + "\n")
    (HERE / "analysis.json").write_text(json.dumps(out, indent=1) + "\n")
    _plot(out)
    print("\n".join(md))
    return 0


def _plot(out: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2), sharey=True)
    for ax, key, title in zip(
        axes,
        ("table_total", "table_held_out"),
        ("Table I total", "held-out six positions"),
        strict=True,
    ):
        for model, data in out["models"].items():
            xs = [100 * r["lifted"] / r["rollouts"] for r in data["seeds"]]
            ys = [100 * r[key] for r in data["seeds"]]
            ax.plot(xs, ys, "o", label=LABEL[model])
            for r, x, y in zip(data["seeds"], xs, ys, strict=True):
                ax.annotate(f"s{r['seed']}", (x, y), textcoords="offset points", xytext=(4, 3))
        ax.set_xlabel("validation success at positions 0-4, seed 1000 [%]")
        ax.set_title(title)
        ax.set_xlim(-5, 105)
        ax.set_ylim(-5, 105)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("success, eval seed 0 [%]")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(HERE / "validation.png", dpi=110)


if __name__ == "__main__":
    sys.exit(main())
