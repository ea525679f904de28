"""results/ss600: CNN+spatial softmax w/ seeds 3 and 4 trained from scratch to 600 epochs; the
tail averages of epochs 260-300 and 560-600 at Table I's 11 x 5 (eval seed 0), paired by seed,
against the rule fixed in README.md before any training: the paired mean gain (+-10 points),
the goal per checkpoint, and whether the reach at the row's end (4.5) is extended. Also the
pooled 300-epoch spread of spatial softmax w/ over every seed measured on this CPU kind (AMD
EPYC, AVX2: seeds 0-2 re-evaluated in results/ensemble/members_seed0). Written so that it runs
on the 300-epoch rows alone, before the 600-epoch ones exist.

Written before any of this folder's rollouts existed (session 22).

    python results/ss600/scripts/analyse.py   # writes analysis.{md,json}
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[3]
HERE = ROOT / "results" / "ss600"
SEEDS = (3, 4)
EPOCHS = (300, 600)
BAND = 0.10  # README.md: a paired mean gain of at least 10 points counts
ROW_END = ("+3.5", "+4.0", "+4.5")  # README.md: the reach error at the row's end
EARLIER_300 = {  # spatial softmax w/, 300 epochs, the same recipe, re-evaluated on AVX2
    0: "results/table1_recon/models/ss-w-s0.pt",
    1: "results/table1_recon/models/ss-w-s1.pt",
    2: "results/table1_seeds/models/ss-w-s2.pt",
}


def name(seed: int, epochs: int) -> str:
    return f"ss-w-s{seed}-e{epochs}"


def checkpoint(seed: int, epochs: int) -> str:
    return f"results/ss600/models/{name(seed, epochs)}.pt"


def summarise(model: dict) -> dict:
    rates = {p: v["success_rate"] for p, v in model["positions"].items()}
    return {
        "rates": rates,
        "total": model["total"],
        "lowest": min(rates.values()),
        "goal": model["total"] >= 0.9 and min(rates.values()) >= 0.6,
    }


def table_rows() -> dict[tuple[int, int], dict]:
    """(seed, epochs) -> Table I row, for the checkpoints evaluated so far."""
    path = HERE / "table1" / "success.json"
    if not path.exists():
        return {}
    models = json.loads(path.read_text())["models"]
    return {
        (s, e): summarise(models[checkpoint(s, e)])
        for s in SEEDS
        for e in EPOCHS
        if checkpoint(s, e) in models
    }


def reach_at_row_end() -> dict[tuple[int, int], dict[str, float | None]]:
    """(seed, epochs) -> mean lateral reach error [cm] at 3.5, 4 and 4.5 over the rollouts that
    descend (None where none descends), from tools/reach_error.py's table1.json."""
    path = HERE / "reach_error" / "table1.json"
    if not path.exists():
        return {}
    summary = json.loads(path.read_text())["summary"]
    out = {}
    for s in SEEDS:
        for e in EPOCHS:
            if name(s, e) in summary:
                per = summary[name(s, e)]["per_position"]
                out[(s, e)] = {p: per[p].get("error_cm_mean") for p in ROW_END}
    return out


def verdict(gain: float) -> str:
    if gain >= BAND:
        return "600 epochs help (>= +10 points)"
    if gain <= -BAND:
        return "600 epochs hurt (<= -10 points)"
    return "no effect shown (within +-10 points)"


def pooled_300(rows: dict) -> dict:
    """Every spatial softmax w/ seed of the recipe at 300 epochs evaluated on this CPU kind."""
    earlier = json.loads((ROOT / "results/ensemble/members_seed0/success.json").read_text())
    group = {
        f"s{s}": summarise(earlier["models"][path]) | {"source": "results/ensemble/members_seed0"}
        for s, path in EARLIER_300.items()
    }
    for (s, e), r in rows.items():
        if e == 300:
            group[f"s{s}"] = r | {"source": "results/ss600/table1"}
    totals = [v["total"] for v in group.values()]
    return {
        "seeds": {k: {"total": v["total"], "lowest": v["lowest"], "source": v["source"]}
                  for k, v in group.items()},
        "mean": float(np.mean(totals)),
        "min": float(np.min(totals)),
        "max": float(np.max(totals)),
        "goal_met": sum(v["goal"] for v in group.values()),
    }  # fmt: skip


def main() -> None:
    rows, reach = table_rows(), reach_at_row_end()
    if not rows:
        raise SystemExit(f"{HERE / 'table1' / 'success.json'}: nothing evaluated yet")
    pct = lambda v: f"{100 * v:.1f}"  # noqa: E731
    positions = list(next(iter(rows.values()))["rates"])
    md = ["# CNN+spatial softmax w/ seeds 3 and 4, 300 and 600 epochs (results/ss600)", ""]
    md += ["Table I's 11 x 5, eval seed 0; each checkpoint the average of five kept epochs", ""]
    md += ["| seed | epochs | " + " | ".join(positions) + " | total | lowest | goal |"]
    md += ["|---" * (len(positions) + 5) + "|"]
    for (s, e), r in sorted(rows.items()):
        cells = " | ".join(f"{100 * r['rates'][p]:.0f}" for p in positions)
        md += [
            f"| {s} | {e} | {cells} | {pct(r['total'])} | {100 * r['lowest']:.0f} | "
            f"{'met' if r['goal'] else 'no'} |"
        ]
    payload: dict = {"rows": {name(s, e): r for (s, e), r in rows.items()}}
    if all((s, e) in rows for s in SEEDS for e in EPOCHS):
        gains = {s: rows[(s, 600)]["total"] - rows[(s, 300)]["total"] for s in SEEDS}
        mean_gain = float(np.mean(list(gains.values())))
        md += ["", "Paired gain, 600 against 300 epochs (the pre-registered comparison):", ""]
        md += [f"- seed {s}: {100 * gains[s]:+.1f} points" for s in SEEDS]
        md += [f"- mean: {100 * mean_gain:+.1f} points: {verdict(mean_gain)}"]
        payload |= {
            "gain_600_vs_300": {f"s{s}": gains[s] for s in SEEDS},
            "mean_gain": mean_gain,
            "verdict": verdict(mean_gain),
        }
    else:
        md += ["", "The 600-epoch rows are not evaluated yet: no paired comparison."]
    if reach:
        md += ["", "Lateral reach error [cm] at the row's end (mean over rollouts that descend):"]
        md += ["", "| seed | epochs | " + " | ".join(ROW_END) + " |", "|---|---|---|---|---|"]
        for (s, e), r in sorted(reach.items()):
            cells = " | ".join("-" if r[p] is None else f"{r[p]:+.1f}" for p in ROW_END)
            md += [f"| {s} | {e} | {cells} |"]
        payload["reach_error_cm"] = {name(s, e): r for (s, e), r in reach.items()}
        pairs = [(reach.get((s, 300)), reach.get((s, 600))) for s in SEEDS]
        if all(a and b and a["+4.5"] is not None and b["+4.5"] is not None for a, b in pairs):
            extended = all(abs(b["+4.5"]) < abs(a["+4.5"]) for a, b in pairs)
            md += ["", f"The reach at 4.5 is extended (both seeds' |error| smaller): {extended}"]
            payload["reach_extended"] = extended
    spread = pooled_300(rows)
    payload["pooled_300"] = spread
    cells = ", ".join(
        f"{k} {pct(v['total'])} ({100 * v['lowest']:.0f})"
        for k, v in sorted(spread["seeds"].items(), key=lambda kv: int(kv[0][1:]))
    )
    md += ["", "Pooled 300-epoch spatial softmax w/ seeds on this CPU kind (AVX2):", ""]
    md += ["| seeds: total (lowest position) | mean | range | goal met |", "|---|---|---|---|"]
    md += [
        f"| {cells} | {pct(spread['mean'])} | {pct(spread['min'])}-{pct(spread['max'])} | "
        f"{spread['goal_met']} of {len(spread['seeds'])} |"
    ]
    (HERE / "analysis.md").write_text("\n".join(md) + "\n")
    (HERE / "analysis.json").write_text(json.dumps(payload, indent=1) + "\n")
    print("\n".join(md))


if __name__ == "__main__":
    main()
