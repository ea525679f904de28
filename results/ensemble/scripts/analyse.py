"""results/ensemble: prediction ensembles against their members alone, paired trial by trial
at Table I's 11 x 5 (eval seed 0), judged by the rule of README.md; the second evaluation
seed (4) beside it when it has run; failure classes of every ensemble.

    python results/ensemble/scripts/analyse.py   # writes analysis.{md,json}, failure_classes.json
"""

from __future__ import annotations

import json
import subprocess
import sys
from itertools import combinations
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[3]
HERE = ROOT / "results" / "ensemble"
E = "results/ensemble/ensembles"
HELPS, HURTS, SELECT_MARGIN = 0.10, -0.10, 0.05  # README.md, "The rule, fixed now"

F6, LONG = "results/table1_fresh600", "results/table1_long"
RE = "results/ensemble/members_seed0/success.json"


def _run(folder: str, run: str) -> tuple[str, str]:
    """(success.json, key) of a row the tool evaluated from its run's tail average."""
    return f"results/{folder}/success.json", f"results/{folder}/runs/{run}/average.pt"


def _fresh(seed: int, epochs: int) -> tuple[str, str]:
    return f"{F6}/table1/success.json", f"{F6}/models/mlp-w-s{seed}-e{epochs}.pt"


# Each member -> (success.json, key) of its seed-0 Table I row on this machine (members.json:
# the first ten replay exactly; the five in STORED were evaluated again here).
MEMBERS = {
    ("mlp", 300, 0): _run("table1_recon", "mlp-w-s0"),
    ("mlp", 300, 1): _run("table1_recon", "mlp-w-s1"),
    ("mlp", 300, 2): (RE, "results/table1_seeds/models/mlp-w-s2.pt"),
    ("mlp", 300, 3): (RE, "results/table1_seeds/models/mlp-w-s3.pt"),
    ("mlp", 300, 4): _run("table1_select", "mlp-w-s4"),
    ("mlp", 300, 5): _run("table1_select", "mlp-w-s5"),
    ("mlp", 300, 6): _fresh(6, 300),
    ("mlp", 300, 7): _fresh(7, 300),
    ("mlp", 600, 4): (f"{LONG}/table1/success.json", f"{LONG}/models/mlp-w-s4-e600.pt"),
    ("mlp", 600, 5): (f"{LONG}/table1/success.json", f"{LONG}/models/mlp-w-s5-e600.pt"),
    ("mlp", 600, 6): _fresh(6, 600),
    ("mlp", 600, 7): _fresh(7, 600),
    ("ss", 300, 0): (RE, "results/table1_recon/models/ss-w-s0.pt"),
    ("ss", 300, 1): (RE, "results/table1_recon/models/ss-w-s1.pt"),
    ("ss", 300, 2): (RE, "results/table1_seeds/models/ss-w-s2.pt"),
}
# The stored rows (another CPU) of the five re-evaluated members, reported beside.
STORED = {
    ("mlp", 300, 2): _run("table1_seeds", "mlp-w-s2"),
    ("mlp", 300, 3): _run("table1_seeds", "mlp-w-s3"),
    ("ss", 300, 0): _run("table1_recon", "ss-w-s0"),
    ("ss", 300, 1): _run("table1_recon", "ss-w-s1"),
    ("ss", 300, 2): _run("table1_seeds", "ss-w-s2"),
}
# (schedule, seed) -> (selection.json, checkpoint): objects lifted of 25 at the validation
# positions 0-4 x 5 (seed 1000), already measured.
SELECT = "results/table1_select/validation/mlp-w/selection.json"
VALIDATION = {
    (300, 0): (SELECT, "results/table1_recon/models/mlp-w-s0.pt"),
    (300, 1): (SELECT, "results/table1_recon/models/mlp-w-s1.pt"),
    (300, 2): (SELECT, "results/table1_seeds/models/mlp-w-s2.pt"),
    (300, 3): (SELECT, "results/table1_seeds/models/mlp-w-s3.pt"),
    (300, 4): (SELECT, "results/table1_select/models/mlp-w-s4.pt"),
    (300, 5): (SELECT, "results/table1_select/models/mlp-w-s5.pt"),
    (300, 6): (f"{F6}/validation/mlp-w-s6/selection.json", f"{F6}/models/mlp-w-s6-e300.pt"),
    (300, 7): (f"{F6}/validation/mlp-w-s7/selection.json", f"{F6}/models/mlp-w-s7-e300.pt"),
    (600, 4): (f"{LONG}/validation/mlp-w-s4/selection.json", f"{LONG}/models/mlp-w-s4-e600.pt"),
    (600, 5): (f"{LONG}/validation/mlp-w-s5/selection.json", f"{LONG}/models/mlp-w-s5-e600.pt"),
    (600, 6): (f"{F6}/validation/mlp-w-s6/selection.json", f"{F6}/models/mlp-w-s6-e600.pt"),
    (600, 7): (f"{F6}/validation/mlp-w-s7/selection.json", f"{F6}/models/mlp-w-s7-e600.pt"),
}
ENSEMBLES = {  # ensemble file -> (encoder, schedule, member seeds)
    f"{E}/mlp-w-e600-x4.toml": ("mlp", 600, (4, 5, 6, 7)),
    **{
        f"{E}/mlp-w-e600-s{a}s{b}.toml": ("mlp", 600, (a, b))
        for a, b in combinations((4, 5, 6, 7), 2)
    },
    **{f"{E}/mlp-w-e300-s{a}s{a + 1}.toml": ("mlp", 300, (a, a + 1)) for a in (0, 2, 4, 6)},
    f"{E}/mlp-w-e300-s0-3.toml": ("mlp", 300, (0, 1, 2, 3)),
    f"{E}/mlp-w-e300-s4-7.toml": ("mlp", 300, (4, 5, 6, 7)),
    f"{E}/mlp-w-e300-x8.toml": ("mlp", 300, tuple(range(8))),
    f"{E}/ss-w-e300-x3.toml": ("ss", 300, (0, 1, 2)),
}


def _row(path: str, key: str) -> dict:
    return json.loads((ROOT / path).read_text())["models"][key]


def _trials(model: dict) -> np.ndarray:
    """(11 positions x 5 trials) of lifted, positions in Table I's order."""
    order = sorted(model["positions"], key=float)
    return np.array([model["positions"][p]["trials"] for p in order], dtype=bool)


def _summary(model: dict) -> dict:
    rates = [model["positions"][p]["success_rate"] for p in sorted(model["positions"], key=float)]
    return {
        "total": model["total"],
        "lowest": min(rates),
        "rates": rates,
        "goal": model["total"] >= 0.9 and min(rates) >= 0.6,
    }


def _lifted_at_validation(schedule: int, seed: int) -> int:
    path, checkpoint = VALIDATION[(schedule, seed)]
    ranking = json.loads((ROOT / path).read_text())["ranking"]
    return next(r["lifted"] for r in ranking if r["path"] == checkpoint)


def main() -> None:
    table, folders = {}, {}  # ensemble file -> its row, and its rollout folder
    for sub in ("table1", "table1_quads"):  # seed 0; the quads were added later (README.md)
        path = HERE / sub / "success.json"
        if path.exists():
            for i, (key, model) in enumerate(json.loads(path.read_text())["models"].items()):
                table[key] = model
                folders[key] = HERE / sub / "rollouts" / f"model{i}"
    members = {k: _row(*v) for k, v in MEMBERS.items()}
    rows, pairs = {}, {300: [], 600: []}
    for path, (encoder, schedule, seeds) in ENSEMBLES.items():
        if path not in table:
            continue  # not evaluated (yet)
        ens = table[path]
        singles = [members[(encoder, schedule, s)] for s in seeds]
        trials = _trials(ens)
        member_trials = np.array([_trials(m) for m in singles])
        row = {
            "encoder": encoder,
            "schedule": schedule,
            "seeds": list(seeds),
            **_summary(ens),
            "members": [m["total"] for m in singles],
            "member_mean": float(np.mean([m["total"] for m in singles])),
            # trial by trial: the ensemble lifted where no member did / failed where all did
            "lifted_where_no_member_did": int((trials & ~member_trials.any(0)).sum()),
            "failed_where_every_member_lifted": int((~trials & member_trials.all(0)).sum()),
        }
        if len(seeds) == 2 and encoder == "mlp":
            val = [_lifted_at_validation(schedule, s) for s in seeds]
            totals = row["members"]
            chosen = totals[0] if val[0] > val[1] else totals[1] if val[1] > val[0] else None
            row["validation_lifted"] = val
            row["validation_selected"] = float(np.mean(totals)) if chosen is None else chosen
            pairs[schedule].append(row)
        rows[Path(path).stem] = row

    verdicts = {}
    for schedule, group in pairs.items():
        gain = float(np.mean([r["total"] - r["member_mean"] for r in group]))
        ens_mean = float(np.mean([r["total"] for r in group]))
        selected = float(np.mean([r["validation_selected"] for r in group]))
        if gain >= HELPS and ens_mean > selected - SELECT_MARGIN:
            verdict = "help"
        elif gain <= HURTS:
            verdict = "hurt"
        else:
            verdict = "no effect shown"
        verdicts[schedule] = {
            "pairs": len(group),
            "ensemble_mean": ens_mean,
            "random_single_mean": float(np.mean([r["member_mean"] for r in group])),
            "validation_selected_mean": selected,
            "mean_gain_over_random_single": gain,
            "verdict": verdict,
        }

    seed4 = {}
    for folder in ("table1_seed4_confirm", "table1_seed4"):
        path = HERE / folder / "success.json"
        if path.exists():
            for k, v in json.loads(path.read_text())["models"].items():
                seed4[Path(k).stem if k.endswith(".toml") else k] = _summary(v)

    stored = {f"{k[0]}-w-s{k[2]}": _row(*v)["total"] for k, v in STORED.items()}
    here = {f"{k[0]}-w-s{k[2]}": members[k]["total"] for k in STORED}

    classes = HERE / "failure_classes.json"
    if not classes.exists():
        tmp = HERE / "_classes"
        tmp.mkdir(exist_ok=True)
        for name, folder in folders.items():
            link = tmp / Path(name).stem
            if not link.exists():
                link.symlink_to(folder.resolve())
        subprocess.run(
            [sys.executable, str(ROOT / "tools/research/failure_classes.py"),
             *sorted(tmp.iterdir()), "--json", str(classes)],
            check=True, capture_output=True,
        )  # fmt: skip
        for link in tmp.iterdir():
            link.unlink()
        tmp.rmdir()
    failure_classes = json.loads(classes.read_text())

    out = {
        "ensembles": rows,
        "train_two": verdicts,
        "seed4": seed4,
        "members_stored_vs_here": {"stored": stored, "here": here},
        "failure_classes": failure_classes,
    }
    (HERE / "analysis.json").write_text(json.dumps(out, indent=1) + "\n")
    (HERE / "analysis.md").write_text(_markdown(out))
    print(_markdown(out))


def _pct(x: float) -> str:
    return f"{100 * x:.1f}"


def _markdown(out: dict) -> str:
    pos = ("-0.5", "0", "0.5", "1", "1.5", "2", "2.5", "3", "3.5", "4", "4.5")
    lines = [
        "# Prediction ensembles against their members (results/ensemble)",
        "",
        "Table I's 11 x 5, eval seed 0; members' rows from the same seed on this machine.",
        "",
        "| ensemble | " + " | ".join(pos) + " | total | members alone | member mean | "
        "gained / lost trials | goal |",
        "|---|" + "---|" * (len(pos) + 5),
    ]
    for name, r in out["ensembles"].items():
        rates = " | ".join(f"{100 * v:.0f}" for v in r["rates"])
        members = ", ".join(_pct(m) for m in r["members"])
        lines.append(
            f"| {name} | {rates} | **{_pct(r['total'])}** | {members} | {_pct(r['member_mean'])} "
            f"| +{r['lifted_where_no_member_did']} / -{r['failed_where_every_member_lifted']} "
            f"| {'yes' if r['goal'] else 'no'} |"
        )
    lines += [
        "",
        "`gained / lost trials`: trials the ensemble lifted where none of its members did, and "
        "trials it failed where every member lifted.",
        "",
        "Train two (README.md's rule): the pair's ensemble against one seed at random (the "
        "mean of the two) and against the seed that validates better (positions 0-4 x 5).",
        "",
        "| schedule | pairs | ensemble | random single | validation-selected | mean gain | "
        "verdict |",
        "|---|---|---|---|---|---|---|",
    ]
    for schedule, v in out["train_two"].items():
        lines.append(
            f"| {schedule} epochs | {v['pairs']} | {_pct(v['ensemble_mean'])} | "
            f"{_pct(v['random_single_mean'])} | {_pct(v['validation_selected_mean'])} | "
            f"{100 * v['mean_gain_over_random_single']:+.1f} | {v['verdict']} |"
        )
    if out["seed4"]:
        lines += [
            "",
            "Evaluation seed 4 (README.md, added): the two ensembles that met 90 % at seed 0 "
            "(no members), then the four-member 600-epoch ensemble and its members.",
            "",
            "| checkpoint | total | lowest | goal |",
            "|---|---|---|---|",
        ]
        for name, s in out["seed4"].items():
            lines.append(
                f"| {name} | {_pct(s['total'])} | {100 * s['lowest']:.0f} | "
                f"{'yes' if s['goal'] else 'no'} |"
            )
    st = out["members_stored_vs_here"]
    lines += [
        "",
        "Members re-evaluated on this machine (stored row from another CPU -> here): "
        + ", ".join(f"{k} {_pct(st['stored'][k])} -> {_pct(st['here'][k])}" for k in st["stored"]),
        "",
        "Failure classes (`tools/research/failure_classes.py`):",
        "",
    ]
    for name, counts in out["failure_classes"].items():
        lines.append(f"- {name}: " + ", ".join(f"{k} {v}" for k, v in sorted(counts.items())))
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
