"""results/ss800_fresh: CNN+spatial softmax w/ fresh seeds 5 and 6 trained from scratch to 800
epochs; the tail averages of epochs 260-300, 560-600 and 760-800 at Table I's 11 x 5 (eval
seed 0), by the rule fixed in README.md before any training: how many of the two use the image
at 800 epochs (reach slope >= 0.5), the goal per checkpoint, and, pooled with seeds 3 and 4
(results/ss600 at 300 and 600 epochs, results/ss800 at 800), whether the recipe's
spatial-softmax schedule becomes 800 epochs. Runs on whichever rows exist so far.

Written before any of this folder's rollouts existed (session 26).

    python results/ss800_fresh/scripts/analyse.py   # writes analysis.{md,json}
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[3]
HERE = ROOT / "results" / "ss800_fresh"
FRESH = (5, 6)
EARLIER = (3, 4)
EPOCHS = (300, 600, 800)
USES_IMAGE_SLOPE = 0.5  # README.md: a run "uses the image"
RECIPE_GAIN = 0.10  # README.md: the paired 800-vs-300 gain over seeds 3-6 the recipe needs
RECIPE_USERS = 3  # README.md: ... and this many of seeds 3-6 using the image at 800
ROW_END = ("+3.5", "+4.0", "+4.5")


def source(seed: int, epochs: int) -> str:
    """The folder whose table1/ holds this (seed, epochs) row."""
    if seed in FRESH:
        return "results/ss800_fresh"
    return "results/ss800" if epochs == 800 else "results/ss600"


def tables(seed: int, epochs: int) -> tuple[Path, Path]:
    """This row's success.json and reach_error json. Seeds 5, 6 at 600 and 800 epochs have
    their own table1_eE/ and reach_error/eE.json (since session 28: an evaluation on another
    machine re-runs, rather than reads back, rollouts whose trajectories are not on disk, so
    each length is evaluated alone; README.md)."""
    folder = ROOT / source(seed, epochs)
    if seed in FRESH and epochs != 300:
        return (
            folder / f"table1_e{epochs}" / "success.json",
            folder / "reach_error" / f"e{epochs}.json",
        )
    return folder / "table1" / "success.json", folder / "reach_error" / "table1.json"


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
    for s in EARLIER + FRESH:
        for e in EPOCHS:
            table, reach = tables(s, e)
            key = f"{source(s, e)}/models/ss-w-s{s}-e{e}.pt"
            if not table.exists():
                continue
            models = json.loads(table.read_text())["models"]
            if key not in models:
                continue
            row = summarise(models[key])
            summary = json.loads(reach.read_text())["summary"] if reach.exists() else {}
            r = summary.get(f"ss-w-s{s}-e{e}")
            if r:
                row["slope"] = r["slope"]
                row["reach_error_cm"] = {
                    p: r["per_position"][p].get("error_cm_mean") for p in ROW_END
                }
            out[(s, e)] = row
    return out


def primary(users: int) -> str:
    return {
        2: "2 of 2: training to 800 epochs makes image use the rule in the seeds measured",
        1: "1 of 2: as results/ss800, a coin flip",
        0: "0 of 2: seed 4 was the exception",
    }[users]


def main() -> None:
    table = rows()
    if not any(s in FRESH for s, _ in table):
        raise SystemExit(f"{HERE}: no Table I row of seeds 5, 6 yet")
    positions = list(next(iter(table.values()))["rates"])
    md = ["# CNN+spatial softmax w/, float32 on the AVX2 CPU, 300 / 600 / 800 epochs", ""]
    md += [
        "Table I's 11 x 5, eval seed 0; each checkpoint the average of five kept epochs "
        "(E-40..E). Seeds 5, 6: this folder; 3, 4: results/ss600 (300, 600), results/ss800 "
        "(800).",
        "",
    ]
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
    md += ["", "Means over the seeds measured at each length:", ""]
    for e in EPOCHS:
        have = [s for s in EARLIER + FRESH if (s, e) in table]
        if have:
            mean = float(np.mean([table[(s, e)]["total"] for s in have]))
            md += [f"- {e} epochs, seeds {have}: {100 * mean:.1f} %"]
            payload[f"mean_{e}"] = {"seeds": have, "mean": mean}
    if all("slope" in table.get((s, 800), {}) for s in FRESH):
        users = sum(table[(s, 800)]["slope"] >= USES_IMAGE_SLOPE for s in FRESH)
        md += ["", f"**Primary** (fresh seeds using the image at 800 epochs): {primary(users)}"]
        payload |= {"fresh_users_800": users, "primary": primary(users)}
        seeds = EARLIER + FRESH
        if all((s, e) in table for s in seeds for e in (300, 800)):
            gain = float(
                np.mean([table[(s, 800)]["total"] - table[(s, 300)]["total"] for s in seeds])
            )
            all_users = sum(table[(s, 800)].get("slope", 0) >= USES_IMAGE_SLOPE for s in seeds)
            change = gain >= RECIPE_GAIN and all_users >= RECIPE_USERS
            goal = sum(table[(s, 800)]["goal"] for s in seeds)
            md += [
                f"- pooled over seeds 3-6: 800 vs 300 epochs {100 * gain:+.1f} points, "
                f"{all_users} of 4 use the image at 800, {goal} of 4 meet the goal; recipe "
                f"schedule becomes 800 epochs: {change}"
            ]
            payload |= {
                "pooled_gain_800_vs_300": gain,
                "pooled_users_800": all_users,
                "pooled_goal_800": goal,
                "recipe_becomes_800": change,
            }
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
