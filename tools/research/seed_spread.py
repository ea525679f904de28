"""The spread of success over training seeds: one row per model, pooled from any number of
``bilateral-eval`` tables (``success.json``), so seeds evaluated in different folders form one
table.

A model's training seed is read from its run folder's name, ``<model>-s<seed>`` (the names
``tools/research/reproduce_table1.py`` gives), e.g.
``results/table1_recon/runs/mlp-w-s0/average.pt`` is model ``mlp-w``, seed 0, or from a
committed checkpoint's name ``<model>-s<seed>-e<epochs>``
(``results/lstm64/models/mlp-w-s6-e600.pt``). Per model: each seed's success, the mean, the
sample standard deviation and the range over seeds, the per-position mean and minimum over
seeds, and the goal (Table I issue: mean >= 90 % with every position's mean >= 60 %) judged on
the mean and on each seed alone. With ``--baseline``, the paired difference (these tables
minus the baseline's, same model and seed) per model: what a change of recipe did, with the
seed's luck taken out.

Written: STEM.md (tables), STEM.json, STEM.png (per-position success, the mean over seeds
with every seed beside it). ``--paper`` puts the paper's Table I beside the models it has a row
for (named ``mlp-wo``, ``mlp-w``, ``ss-wo``, ``ss-w``): a column, rows per position, and one
panel per model with the paper's row dashed.

    python tools/research/seed_spread.py results/table1_recon/success.json \\
        results/table1_seeds/success.json --out results/table1_seeds/spread
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

# <model>-s<seed>, or a committed checkpoint's <model>-s<seed>-e<epochs> (mlp-w-s6-e600.pt)
RUN_NAME = re.compile(r"^(?P<model>.+)-s(?P<seed>\d+)(?:-e\d+)?$")
#: Run names (tools/research/reproduce_table1.py's variants) with a row in the paper's Table I.
PAPER_ROWS = {
    "mlp-wo": ("mlp", False),
    "mlp-w": ("mlp", True),
    "ss-wo": ("spatial-softmax", False),
    "ss-w": ("spatial-softmax", True),
}
PANEL_TITLES = {
    "mlp-wo": "CNN + MLP, w/o each-layer input (mlp-wo)",
    "mlp-w": "CNN + MLP, w/ each-layer input (mlp-w)",
    "ss-wo": "CNN + spatial softmax, w/o each-layer input (ss-wo)",
    "ss-w": "CNN + spatial softmax, w/ each-layer input (ss-w)",
}
GOAL_TOTAL = 0.90  # Table I issue: each-layer input >= 90 % ...
GOAL_POSITION = 0.60  # ... with every position >= 60 %


class SpreadError(ValueError):
    """A table that cannot be pooled; the message names the file and what was expected."""


@dataclass
class Pooled:
    """Success of every (model, seed) run of the tables, at the shared positions."""

    positions: list[float]
    trials: int
    # model -> seed -> per-position success rates (fractions, in ``positions`` order)
    runs: dict[str, dict[int, np.ndarray]] = field(default_factory=dict)
    sources: dict[tuple[str, int], str] = field(default_factory=dict)


def run_identity(checkpoint: str) -> tuple[str, int]:
    """(model, training seed) from a checkpoint path whose folder is ``<model>-s<seed>``."""
    path = Path(checkpoint)
    for name in (path.parent.name, path.stem):
        match = RUN_NAME.match(name)
        if match:
            return match["model"], int(match["seed"])
    raise SpreadError(
        f"cannot tell the training seed of {checkpoint}: its run folder should be named "
        "<model>-s<seed> (as tools/research/reproduce_table1.py names runs)"
    )


def pool(tables: list[Path]) -> Pooled:
    """Every model row of ``tables`` (bilateral-eval success.json files), by model and seed."""
    pooled: Pooled | None = None
    for table in tables:
        try:
            report = json.loads(table.read_text())
        except FileNotFoundError:
            raise SpreadError(f"{table}: no such file") from None
        except json.JSONDecodeError as err:
            raise SpreadError(f"{table}: not JSON ({err})") from None
        if not isinstance(report, dict) or not {"positions", "trials", "models"} <= set(report):
            raise SpreadError(
                f"{table}: not a bilateral-eval success.json (expected the keys positions, "
                "trials and models)"
            )
        positions = [float(p) for p in report["positions"]]
        if pooled is None:
            pooled = Pooled(positions, int(report["trials"]))
        elif positions != pooled.positions or int(report["trials"]) != pooled.trials:
            raise SpreadError(
                f"{table}: positions {positions} x {report['trials']} trials, but the first "
                f"table has {pooled.positions} x {pooled.trials}; pool only tables of one protocol"
            )
        for checkpoint, row in report["models"].items():
            try:
                model, seed = run_identity(checkpoint)
            except SpreadError as err:
                raise SpreadError(f"{table}: {err}") from None
            if (model, seed) in pooled.sources:
                raise SpreadError(
                    f"{table}: {model} seed {seed} ({checkpoint}) is already in "
                    f"{pooled.sources[model, seed]}; each training seed may count once"
                )
            try:
                rates = [float(row["positions"][f"{p:g}"]["success_rate"]) for p in positions]
            except KeyError as err:
                raise SpreadError(f"{table}: {checkpoint} has no success_rate for {err}") from None
            pooled.runs.setdefault(model, {})[seed] = np.array(rates)
            pooled.sources[model, seed] = str(table)
    if pooled is None:
        raise SpreadError("no tables given")
    return pooled


def meets_goal(per_position: np.ndarray, total: float, goal_total: float, goal_position: float):
    """The Table I goal: total >= goal_total and every position >= goal_position."""
    return bool(total >= goal_total - 1e-9 and np.all(per_position >= goal_position - 1e-9))


def summarize(pooled: Pooled, goal_total: float, goal_position: float) -> dict:
    """Per model: seeds, success per seed, mean, sd, range, per-position mean and min, goal."""
    summary = {}
    for model, by_seed in pooled.runs.items():
        seeds = sorted(by_seed)
        grid = np.stack([by_seed[s] for s in seeds])  # seeds x positions
        totals = grid.mean(axis=1)
        per_position_mean = grid.mean(axis=0)
        summary[model] = {
            "seeds": seeds,
            "success": {str(s): float(t) for s, t in zip(seeds, totals, strict=True)},
            "mean": float(totals.mean()),
            "sd": float(totals.std(ddof=1)) if len(seeds) > 1 else None,
            "min": float(totals.min()),
            "max": float(totals.max()),
            "position_mean": per_position_mean.tolist(),
            "position_min": grid.min(axis=0).tolist(),
            "goal_on_mean": meets_goal(
                per_position_mean, float(totals.mean()), goal_total, goal_position
            ),
            "seeds_meeting_goal": [
                s
                for s, row, t in zip(seeds, grid, totals, strict=True)
                if meets_goal(row, float(t), goal_total, goal_position)
            ],
        }
    return summary


def paper_rows(pooled: Pooled, summary: dict) -> dict:
    """Per model with a row in the paper's Table I (PAPER_ROWS): the paper's success at the
    pooled positions and its printed total (fractions). Empty unless every pooled position is
    one of the paper's."""
    from learning.evaluate import PAPER_TABLE1, PAPER_TABLE1_POSITIONS

    grid = [float(p) for p in PAPER_TABLE1_POSITIONS]
    if not all(any(abs(p - g) < 1e-9 for g in grid) for p in pooled.positions):
        return {}
    rows = {}
    for model in summary:
        if model not in PAPER_ROWS:
            continue
        row = PAPER_TABLE1[PAPER_ROWS[model]]
        rows[model] = {
            "position": [row[grid.index(p)] / 100 for p in pooled.positions],
            "total": row[-1] / 100,
        }
    return rows


def paired_differences(pooled: Pooled, baseline: Pooled) -> dict:
    """Per model: success minus the baseline's for each training seed in both."""
    if pooled.positions != baseline.positions or pooled.trials != baseline.trials:
        raise SpreadError(
            f"the baseline's protocol ({baseline.positions} x {baseline.trials}) differs from "
            f"the tables' ({pooled.positions} x {pooled.trials})"
        )
    paired = {}
    for model, by_seed in pooled.runs.items():
        common = sorted(set(by_seed) & set(baseline.runs.get(model, {})))
        if not common:
            continue
        diffs = np.array([by_seed[s].mean() - baseline.runs[model][s].mean() for s in common])
        paired[model] = {
            "seeds": common,
            "difference": {str(s): float(d) for s, d in zip(common, diffs, strict=True)},
            "mean": float(diffs.mean()),
            "min": float(diffs.min()),
            "max": float(diffs.max()),
        }
    return paired


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{100 * x:.1f}"


def _markdown(
    pooled: Pooled, summary: dict, paired: dict | None, goals: tuple, paper: dict | None = None
) -> str:
    paper = paper or {}
    lines = [
        f"# Success over training seeds ({len(pooled.positions)} positions x {pooled.trials} "
        "trials)",
        "",
        f"Goal: mean >= {100 * goals[0]:.0f} % with every position's mean >= "
        f"{100 * goals[1]:.0f} %.",
        "",
        "| model | seeds | success per seed [%] | mean | sd | range | goal on the mean | "
        "seeds meeting it alone |" + (" paper |" if paper else ""),
        "|---|---|---|---|---|---|---|---|" + ("---|" if paper else ""),
    ]
    for model, s in summary.items():
        per_seed = " / ".join(_pct(v) for v in s["success"].values())
        alone = ", ".join(str(k) for k in s["seeds_meeting_goal"]) or "none"
        lines.append(
            f"| {model} | {', '.join(map(str, s['seeds']))} | {per_seed} | {_pct(s['mean'])} | "
            f"{_pct(s['sd'])} | {_pct(s['min'])}-{_pct(s['max'])} | "
            f"{'met' if s['goal_on_mean'] else 'missed'} | {alone} |"
            + (f" {_pct(paper[model]['total']) if model in paper else '-'} |" if paper else "")
        )
    header = " | ".join(f"{p:g}" for p in pooled.positions)
    lines += [
        "",
        "Per position, mean over seeds (minimum over seeds) [%]:",
        "",
        f"| model | {header} |",
        "|---|" + "---|" * len(pooled.positions),
    ]
    for model, s in summary.items():
        cells = " | ".join(
            f"{100 * m:.0f} ({100 * n:.0f})"
            for m, n in zip(s["position_mean"], s["position_min"], strict=True)
        )
        lines.append(f"| {model} | {cells} |")
        if model in paper:
            cells = " | ".join(f"{100 * v:.0f}" for v in paper[model]["position"])
            lines.append(f"| {model}, paper | {cells} |")
    if paper:
        lines += [
            "",
            "The paper's rows are its Table I as printed (learning.evaluate.PAPER_TABLE1; its "
            "CNN+MLP w/o rates average to 27.3 %, its printed total is 29.1 %).",
        ]
    if paired is not None:
        lines += [
            "",
            "Paired against the baseline (same model and training seed) [points]:",
            "",
            "| model | seeds | difference per seed | mean | range |",
            "|---|---|---|---|---|",
        ]
        for model, d in paired.items():
            per_seed = " / ".join(f"{100 * v:+.1f}" for v in d["difference"].values())
            lines.append(
                f"| {model} | {', '.join(map(str, d['seeds']))} | {per_seed} | "
                f"{100 * d['mean']:+.1f} | {100 * d['min']:+.1f} to {100 * d['max']:+.1f} |"
            )
    lines += ["", "Tables: " + ", ".join(sorted(set(pooled.sources.values()))), ""]
    return "\n".join(lines)


def _plot(path: Path, pooled: Pooled, summary: dict, paper: dict | None = None) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if paper:
        _plot_beside_paper(path, pooled, summary, paper, plt)
        return

    fig, ax = plt.subplots(figsize=(10.5, 4.5))
    for k, (model, s) in enumerate(summary.items()):
        label = f"{model}: {_pct(s['mean'])} % (sd {_pct(s['sd'])}, {len(s['seeds'])} seeds)"
        _draw_seeds(ax, pooled, model, s, f"C{k}", label)
    ax.axhline(100 * GOAL_POSITION, color="0.5", ls=":", lw=1)
    ax.set_xlabel("object position [grid units]")
    ax.set_ylabel("success [%]")
    ax.set_ylim(-3, 103)
    ax.set_title("Success per position: mean over training seeds (thick), each seed (thin)")
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _draw_seeds(ax, pooled: Pooled, model: str, s: dict, color: str, label: str) -> None:
    """A model's seeds per position (thin) and their mean (thick, labelled)."""
    for seed in s["seeds"]:
        ax.plot(pooled.positions, 100 * pooled.runs[model][seed], color=color, lw=0.7, alpha=0.35)
    ax.plot(
        pooled.positions,
        100 * np.array(s["position_mean"]),
        color=color,
        lw=2.2,
        marker="o",
        label=label,
    )


def _plot_beside_paper(path: Path, pooled: Pooled, summary: dict, paper: dict, plt) -> None:
    """One panel per model: each seed (thin), their mean (thick), the paper's row (dashed)."""
    models = list(summary)
    ncols = 2 if len(models) > 1 else 1
    nrows = (len(models) + ncols - 1) // ncols
    fig, axes = plt.subplots(
        nrows, ncols, figsize=(6.0 * ncols, 3.4 * nrows), squeeze=False, sharey=True
    )
    for k, model in enumerate(models):
        ax, s = axes[k // ncols][k % ncols], summary[model]
        label = f"ours: {_pct(s['mean'])} % (mean of {len(s['seeds'])} seeds, thin: each)"
        _draw_seeds(ax, pooled, model, s, f"C{k}", label)
        if model in paper:
            ax.plot(
                pooled.positions,
                100 * np.array(paper[model]["position"]),
                color="k",
                ls="--",
                lw=1.4,
                marker="s",
                ms=3,
                label=f"paper: {_pct(paper[model]['total'])} %",
            )
        ax.axhline(100 * GOAL_POSITION, color="0.5", ls=":", lw=1)
        ax.set_title(PANEL_TITLES.get(model, model), fontsize=10)
        ax.set_ylim(-3, 103)
        ax.set_xlabel("object position [grid units]")
        ax.set_ylabel("success [%]")
        ax.legend(fontsize=7, loc="best")
    for k in range(len(models), nrows * ncols):
        axes[k // ncols][k % ncols].set_visible(False)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="seed_spread",
        description="Success over training seeds, pooled from bilateral-eval tables.",
    )
    parser.add_argument("tables", nargs="+", type=Path, help="bilateral-eval success.json files")
    parser.add_argument("--out", type=Path, required=True, help="output stem: STEM.md/json/png")
    parser.add_argument(
        "--baseline",
        nargs="+",
        type=Path,
        default=None,
        help="success.json files of another recipe: adds the paired difference per seed",
    )
    parser.add_argument(
        "--goal-total", type=float, default=GOAL_TOTAL, help="goal on the mean (fraction)"
    )
    parser.add_argument(
        "--goal-position",
        type=float,
        default=GOAL_POSITION,
        help="goal on every position's mean (fraction)",
    )
    parser.add_argument(
        "--paper",
        action="store_true",
        help="beside the paper's Table I: a paper column and rows for the models named "
        "mlp-wo, mlp-w, ss-wo, ss-w, and one panel per model with the paper's row dashed",
    )
    parser.add_argument("--force", action="store_true", help="overwrite existing outputs")
    args = parser.parse_args(argv)

    outputs = [args.out.with_suffix(s) for s in (".md", ".json", ".png")]
    existing = [str(p) for p in outputs if p.exists()]
    if existing and not args.force:
        print(f"seed_spread: error: {', '.join(existing)} exist; pass --force", file=sys.stderr)
        return 2
    try:
        pooled = pool(args.tables)
        summary = summarize(pooled, args.goal_total, args.goal_position)
        paired = paired_differences(pooled, pool(args.baseline)) if args.baseline else None
        paper = paper_rows(pooled, summary) if args.paper else None
        if args.paper and not paper:
            raise SpreadError(
                "--paper: no model named mlp-wo, mlp-w, ss-wo or ss-w at the paper's positions "
                f"(models: {', '.join(summary)}; positions: {pooled.positions})"
            )
    except SpreadError as err:
        print(f"seed_spread: error: {err}", file=sys.stderr)
        return 2
    args.out.parent.mkdir(parents=True, exist_ok=True)
    goals = (args.goal_total, args.goal_position)
    outputs[0].write_text(_markdown(pooled, summary, paired, goals, paper))
    record = {
        "positions": pooled.positions,
        "trials": pooled.trials,
        "goal": {"total": goals[0], "position": goals[1]},
        "models": summary,
        "paired": paired,
        "paper": paper,
        "tables": [str(t) for t in args.tables],
        "baseline": [str(t) for t in args.baseline] if args.baseline else None,
    }
    outputs[1].write_text(json.dumps(record, indent=1) + "\n")
    _plot(outputs[2], pooled, summary, paper)
    print(f"wrote {', '.join(map(str, outputs))}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
