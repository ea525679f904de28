"""results/ss800_fresh, third question (README.md): with all four float32 spatial-softmax w/
trainings of this CPU at 800 epochs (seeds 3-6), do the two K-training recipes meet Table I's
goal (>= 90 %, every position >= 60 %)? (a) the seed bilateral-select chooses by validation
rollouts at the training positions (select/selection.json; its 11 x 5 row is the one already
evaluated), (b) the prediction ensemble of the four (ensemble/success.json). Both reported
beside the single networks; neither changes a Table I cell.

Written before any 800-epoch rollout of seeds 5, 6 existed (session 27).

    python results/ss800_fresh/scripts/analyse_recipes.py   # writes recipes.{md,json}
"""

from __future__ import annotations

import json
from pathlib import Path

from analyse import tables  # this folder's per-length table layout, one place (analyse.py)

ROOT = Path(__file__).resolve().parents[3]
HERE = ROOT / "results" / "ss800_fresh"
MEMBERS = {
    3: "results/ss800/models/ss-w-s3-e800.pt",
    4: "results/ss800/models/ss-w-s4-e800.pt",
    5: "results/ss800_fresh/models/ss-w-s5-e800.pt",
    6: "results/ss800_fresh/models/ss-w-s6-e800.pt",
}
ENSEMBLE = "results/ss800_fresh/models/ss-w-e800-x4.toml"


def row(model: dict) -> dict:
    rates = {p: v["success_rate"] for p, v in model["positions"].items()}
    lowest = min(rates.values())
    return {
        "rates": rates,
        "total": model["total"],
        "lowest": lowest,
        "goal": model["total"] >= 0.9 and lowest >= 0.6,
    }


def load(path: Path, what: str) -> dict:
    if not path.exists():
        raise SystemExit(f"{path}: missing ({what}; run scripts/recipes_800.sh first)")
    return json.loads(path.read_text())


def main() -> None:
    singles = {}
    for seed, ckpt in MEMBERS.items():
        models = load(tables(seed, 800)[0], "Table I rows")["models"]
        if ckpt not in models:
            raise SystemExit(f"{tables(seed, 800)[0]}: no row for {ckpt}")
        singles[seed] = row(models[ckpt])
    selection = load(HERE / "select" / "selection.json", "the validation rollouts")
    chosen = selection["selected"]
    chosen_seed = next(s for s, c in MEMBERS.items() if c == chosen)
    ensemble_models = load(HERE / "ensemble" / "success.json", "the ensemble's rollouts")["models"]
    if ENSEMBLE not in ensemble_models:
        raise SystemExit(f"{HERE / 'ensemble' / 'success.json'}: no row for {ENSEMBLE}")
    ensemble = row(ensemble_models[ENSEMBLE])
    positions = list(ensemble["rates"])

    def line(name: str, r: dict) -> str:
        cells = " | ".join(f"{100 * r['rates'][p]:.0f}" for p in positions)
        goal = "met" if r["goal"] else "no"
        return f"| {name} | {cells} | {100 * r['total']:.1f} | {100 * r['lowest']:.0f} | {goal} |"

    md = ["# Four 800-epoch spatial-softmax w/ trainings: selection and ensemble", ""]
    md += [
        "Table I's 11 x 5, evaluation seed 0 (seeds 3, 4: results/ss800; 5, 6: this folder).",
        "",
    ]
    md += ["| network or recipe | " + " | ".join(positions) + " | total | lowest | goal |"]
    md += ["|---" * (len(positions) + 4) + "|"]
    for seed, r in singles.items():
        md += [line(f"seed {seed}", r)]
    md += [line(f"(a) selected by validation: seed {chosen_seed}", singles[chosen_seed])]
    md += [line("(b) ensemble of the four", ensemble)]
    md += [
        "",
        f"Validation ({selection['rule']}; positions {selection['positions']}, "
        f"{selection['trials']} trials, seed {selection['seed']}):",
        "",
    ]
    md += ["| seed | lifted | placed | rollouts |", "|---|---|---|---|"]
    for r in selection["ranking"]:
        md += [f"| {r['seed']} | {r['lifted']} | {r['placed']} | {r['rollouts']} |"]
    payload = {
        "singles": {f"s{s}": r for s, r in singles.items()},
        "selected_seed": chosen_seed,
        "selected": singles[chosen_seed],
        "ensemble": ensemble,
        "validation": selection["ranking"],
    }
    (HERE / "recipes.md").write_text("\n".join(md) + "\n")
    (HERE / "recipes.json").write_text(json.dumps(payload, indent=1) + "\n")
    print("\n".join(md))


if __name__ == "__main__":
    main()
