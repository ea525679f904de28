"""Round 5's registered choice (README.md): one ensembling decay m for the recipe, the most
validation wipes summed over the three training seeds; a candidate replaces 0.01 only with
strictly more; between candidates a tie goes to more ink erased, then to -0.1."""

import json
import os
from pathlib import Path

OUT = Path(os.environ.get("OUT", Path(__file__).resolve().parents[1]))
RECIPE = {  # round 3's chosen epochs, validated at the same seeds (val3/)
    0: OUT / "val3/bilateral-s0/e0014/success.json",
    1: OUT / "val3/bilateral-s1/e0020/success.json",
    2: OUT / "val3/bilateral-s2/epoch_0012/success.json",
}


def figures(paths: list[Path]) -> dict:
    rows = [r for p in paths for r in json.loads(p.read_text())["rollouts"]]
    return {
        "wipes": sum(bool(r["success"]) for r in rows),
        "rollouts": len(rows),
        "ink_erased": round(sum(r["erased_fraction"] for r in rows) / len(rows), 4),
        "per_seed_wipes": [
            sum(bool(r["success"]) for r in json.loads(p.read_text())["rollouts"]) for p in paths
        ],
    }


def main() -> None:
    table = {"0.01": figures(list(RECIPE.values()))}
    for m in ("-0.1", "-0.5"):
        table[m] = figures([OUT / f"val5/bilateral-s{s}/m{m}/success.json" for s in (0, 1, 2)])
    best = max(
        ("-0.1", "-0.5"), key=lambda m: (table[m]["wipes"], table[m]["ink_erased"], m == "-0.1")
    )
    chosen = best if table[best]["wipes"] > table["0.01"]["wipes"] else "0.01"
    choice = {"rule": __doc__.strip(), "validation": table, "chosen_m": chosen}
    (OUT / "val5/choice.json").write_text(json.dumps(choice, indent=2) + "\n")
    print(json.dumps(choice, indent=2))


if __name__ == "__main__":
    main()
