"""results/ensemble_fresh: the fresh seeds alone and their pre-registered ensembles (README.md)
at Table I's 11 x 5, evaluation seed 0, from every ``seeds-*/`` folder that eval.sh wrote:
each member's row, each ensemble's row beside its members' mean (one seed at random) and the
goal check. Writes analysis.md and analysis.json next to README.md.

    python results/ensemble_fresh/scripts/analyse.py
"""

import json
from pathlib import Path

HERE = Path(__file__).resolve().parents[1]
POSITIONS = ["-0.5", "0", "0.5", "1", "1.5", "2", "2.5", "3", "3.5", "4", "4.5"]


def rates(model: dict) -> list[float]:
    return [100 * model["positions"][p]["success_rate"] for p in POSITIONS]


def meets_goal(model: dict) -> bool:
    return 100 * model["total"] >= 90.0 and min(rates(model)) >= 60.0


def main() -> None:
    members, ensembles = {}, {}
    for folder in sorted(HERE.glob("seeds-*")):
        if (folder / "success.json").exists():  # ensemble.sh writes the ensemble alone
            for path, model in json.loads((folder / "success.json").read_text())["models"].items():
                members[Path(path).parent.name] = model
        table = folder / "ensembles" / "success.json"
        if table.exists():
            for path, model in json.loads(table.read_text())["models"].items():
                ensembles[Path(path).stem] = model
    head = "| policy | " + " | ".join(POSITIONS) + " | total | lowest | goal |"
    rule = "|" + "---|" * (len(POSITIONS) + 4)
    lines = ["# Fresh seeds and their ensembles (eval seed 0, 11 x 5)", "", head, rule]
    out = {"members": {}, "ensembles": {}}
    for name, model in sorted(members.items(), key=lambda kv: int(kv[0].rsplit("-s", 1)[1])):
        r = rates(model)
        lines.append(
            f"| {name} | "
            + " | ".join(f"{v:.0f}" for v in r)
            + f" | {100 * model['total']:.1f} | {min(r):.0f} | "
            + ("met" if meets_goal(model) else "-")
            + " |"
        )
        out["members"][name] = {"total": 100 * model["total"], "rates": r}
    for name, model in sorted(ensembles.items()):
        seeds = [int(s) for s in name.split("-s", 1)[1].split("-")]
        alone = [100 * members[f"mlp-w-s{s}"]["total"] for s in seeds]
        r = rates(model)
        lines.append(
            f"| **{name}** | "
            + " | ".join(f"{v:.0f}" for v in r)
            + f" | **{100 * model['total']:.1f}** | {min(r):.0f} | "
            + f"{'met' if meets_goal(model) else 'missed'} |"
        )
        out["ensembles"][name] = {
            "total": 100 * model["total"],
            "rates": r,
            "members_mean": sum(alone) / len(alone),
            "minus_members_mean": 100 * model["total"] - sum(alone) / len(alone),
            "goal": meets_goal(model),
        }
    lines += [
        "",
        "| ensemble | members alone | their mean (one seed at random) | ensemble - mean |",
        "|---|---|---|---|",
    ]
    for name, e in out["ensembles"].items():
        seeds = [int(s) for s in name.split("-s", 1)[1].split("-")]
        alone = " / ".join(f"{out['members'][f'mlp-w-s{s}']['total']:.1f}" for s in seeds)
        lines.append(
            f"| {name} | {alone} | {e['members_mean']:.1f} | {e['minus_members_mean']:+.1f} |"
        )
    (HERE / "analysis.md").write_text("\n".join(lines) + "\n")
    (HERE / "analysis.json").write_text(json.dumps(out, indent=1) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
