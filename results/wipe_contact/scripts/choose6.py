"""Round 6's registered choice (README.md): m = 0.1 replaces the recipe's 0.01 only with
strictly more validation wipes summed over the three training seeds."""

import json
import os
from pathlib import Path

from choose5 import RECIPE, figures

OUT = Path(os.environ.get("OUT", Path(__file__).resolve().parents[1]))


def main() -> None:
    table = {"0.01": figures(list(RECIPE.values()))}
    table["0.1"] = figures([OUT / f"val6/bilateral-s{s}/m0.1/success.json" for s in (0, 1, 2)])
    chosen = "0.1" if table["0.1"]["wipes"] > table["0.01"]["wipes"] else "0.01"
    choice = {"rule": __doc__.strip(), "validation": table, "chosen_m": chosen}
    (OUT / "val6/choice.json").write_text(json.dumps(choice, indent=2) + "\n")
    print(json.dumps(choice, indent=2))


if __name__ == "__main__":
    main()
