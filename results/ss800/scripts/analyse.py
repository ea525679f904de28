"""results/ss800: results/ss600's CNN+spatial softmax w/ seeds 3 and 4 resumed to 800 epochs;
the tail averages of epochs 760-800 at Table I's 11 x 5 (eval seed 0) against the same seeds'
600-epoch rows (results/ss600, the same perturbations), by the rule fixed in README.md before
any training: the paired mean gain (+-10 points), the goal per checkpoint, whether seed 3
starts to use the image (reach slope >= 0.5), and the reach error at the row's end.

Written before any of this folder's rollouts existed (session 24).

    python results/ss800/scripts/analyse.py   # writes analysis.{md,json}
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[3]
HERE = ROOT / "results" / "ss800"
SEEDS = (3, 4)
BAND = 0.10  # README.md: a paired mean gain of at least 10 points counts
USES_IMAGE_SLOPE = 0.5  # README.md: seed 3 "starts to use the image"
ROW_END = ("+3.5", "+4.0", "+4.5")
SOURCES = {  # epochs -> (folder, checkpoint path pattern as bilateral-eval recorded it)
    600: ("results/ss600", "results/ss600/models/ss-w-s{s}-e600.pt"),
    800: ("results/ss800", "results/ss800/models/ss-w-s{s}-e800.pt"),
}


def summarise(model: dict) -> dict:
    rates = {p: v["success_rate"] for p, v in model["positions"].items()}
    return {
        "rates": rates,
        "total": model["total"],
        "lowest": min(rates.values()),
        "goal": model["total"] >= 0.9 and min(rates.values()) >= 0.6,
    }


def rows() -> dict[tuple[int, int], dict]:
    """(seed, epochs) -> Table I row with the reach slope and error at the row's end."""
    out = {}
    for epochs, (folder, pattern) in SOURCES.items():
        table = ROOT / folder / "table1" / "success.json"
        reach = ROOT / folder / "reach_error" / "table1.json"
        if not table.exists():
            continue
        models = json.loads(table.read_text())["models"]
        summary = json.loads(reach.read_text())["summary"] if reach.exists() else {}
        for s in SEEDS:
            key = pattern.format(s=s)
            if key not in models:
                continue
            row = summarise(models[key])
            r = summary.get(f"ss-w-s{s}-e{epochs}")
            if r:
                row["slope"] = r["slope"]
                row["reach_error_cm"] = {
                    p: r["per_position"][p].get("error_cm_mean") for p in ROW_END
                }
            out[(s, epochs)] = row
    return out


def verdict(gain: float) -> str:
    if gain >= BAND:
        return "800 epochs help (>= +10 points)"
    if gain <= -BAND:
        return "800 epochs hurt (<= -10 points)"
    return "no effect shown (within +-10 points)"


def main() -> None:
    table = rows()
    if not any(e == 800 for _, e in table):
        raise SystemExit(f"{HERE / 'table1' / 'success.json'}: the 800-epoch rows are missing")
    positions = list(next(iter(table.values()))["rates"])
    md = ["# CNN+spatial softmax w/ seeds 3 and 4, 600 and 800 epochs (results/ss800)", ""]
    md += ["Table I's 11 x 5, eval seed 0; each checkpoint the average of five kept epochs;", ""]
    md += ["| seed | epochs | " + " | ".join(positions) + " | total | lowest | goal | slope |"]
    md += ["|---" * (len(positions) + 6) + "|"]
    for (s, e), r in sorted(table.items()):
        cells = " | ".join(f"{100 * r['rates'][p]:.0f}" for p in positions)
        slope = f"{r['slope']:.2f}" if "slope" in r else "-"
        md += [
            f"| {s} | {e} | {cells} | {100 * r['total']:.1f} | {100 * r['lowest']:.0f} | "
            f"{'met' if r['goal'] else 'no'} | {slope} |"
        ]
    payload: dict = {"rows": {f"ss-w-s{s}-e{e}": r for (s, e), r in table.items()}}
    if all((s, e) in table for s in SEEDS for e in SOURCES):
        gains = {s: table[(s, 800)]["total"] - table[(s, 600)]["total"] for s in SEEDS}
        mean_gain = float(np.mean(list(gains.values())))
        md += ["", "Paired gain, 800 against 600 epochs (the pre-registered comparison):", ""]
        md += [f"- seed {s}: {100 * gains[s]:+.1f} points" for s in SEEDS]
        md += [f"- mean: {100 * mean_gain:+.1f} points: {verdict(mean_gain)}"]
        payload |= {
            "gain_800_vs_600": {f"s{s}": gains[s] for s in SEEDS},
            "mean_gain": mean_gain,
            "verdict": verdict(mean_gain),
        }
    if "slope" in table.get((3, 800), {}):
        uses = table[(3, 800)]["slope"] >= USES_IMAGE_SLOPE
        md += ["", f"Seed 3 starts to use the image (slope >= {USES_IMAGE_SLOPE}): {uses}"]
        payload["seed3_uses_image"] = uses
    md += ["", "Lateral reach error [cm] at the row's end (mean over rollouts that descend):"]
    md += ["", "| seed | epochs | " + " | ".join(ROW_END) + " |", "|---|---|---|---|---|"]
    for (s, e), r in sorted(table.items()):
        err = r.get("reach_error_cm", {})
        cells = " | ".join("-" if err.get(p) is None else f"{err[p]:+.1f}" for p in ROW_END)
        md += [f"| {s} | {e} | {cells} |"]
    (HERE / "analysis.md").write_text("\n".join(md) + "\n")
    (HERE / "analysis.json").write_text(json.dumps(payload, indent=1) + "\n")
    print("\n".join(md))


if __name__ == "__main__":
    main()
