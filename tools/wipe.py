"""The force task's research tool: the operator's wipes, the report of several evaluations
(table and force plot) and the closed-loop choice of a checkpoint. Collection and evaluation
are the product's (``--task wipe``):

    python tools/wipe.py operator --trials 5 --json OUT.json
    bilateral-collect --task wipe --out DATA [--heights 0 1 2 3 4 --per-position 5 ...]
    bilateral-train --family chunked --data DATA --config CONFIG.toml --out RUN --seed S
    bilateral-eval --task wipe --policy RUN/best.pt --out EVAL [--trials 5 --workers 2]
                   [--horizon-scale 1.0] [--heights CM ...] [--stiffness N/M] [--seed 1]
    python tools/wipe.py report --eval NAME=EVAL [NAME=EVAL ...] --out REPORT
    python tools/wipe.py choose --eval e12=VAL12 e14=VAL14 ... --json CHOSEN.json

``CONFIG.toml`` sets ``[model] signals`` (bilateral, position, force-input: learning.chunked).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from bilateral.storage import write_json_atomic
from bilateral.tasks.wipe.operator import TARGET_FORCE_N
from learning.wipe_eval import markdown_table, summarise
from robot_model import seeds
from sim.wipe import EVAL_HEIGHTS, height_index


def trial_seed(height_index: int, trial: int, seed: int = 0) -> int:
    return seeds.wipe_trial_seed(seed, height_index, trial)


def _operator(args) -> int:
    from bilateral.session import BilateralSession
    from bilateral.tasks.wipe.operator import demo_force, run_wipe
    from sim.scene import Scene, SceneConfig
    from sim.wipe import WipePad

    pad = WipePad()
    session = BilateralSession(scene=Scene(SceneConfig(wipe_pad=pad)))
    rows = []
    for i, height in enumerate(EVAL_HEIGHTS):
        for t in range(args.first_trial, args.first_trial + args.trials):
            seed = trial_seed(i, t)
            force = demo_force(seed)
            result = run_wipe(session, pad, height, force, seed)
            rows.append({"height_m": height, "seed": seed, "target_force_n": round(force, 3),
                         **result.as_dict(force)})  # fmt: skip
        ok = sum(r["success"] for r in rows if r["height_m"] == height)
        print(f"height {height * 100:+.1f} cm: {ok}/{args.trials}", flush=True)
    summary = summarise(rows, args.trials)
    write_json_atomic(args.json, {"rollouts": rows, **summary})
    print(f"operator: {summary['success_rate']:.1%}; wrote {args.json}")
    return 0


def _operator_traces(heights_m) -> dict[float, np.ndarray]:
    """The operator's normal force every 10 ticks [N] at each height [m] (its first evaluation
    trial's seed, F* = 3 N as for the policies), keyed by the height in cm."""
    from bilateral.session import BilateralSession
    from bilateral.tasks.wipe.operator import run_wipe
    from sim.scene import Scene, SceneConfig
    from sim.wipe import WipePad

    pad = WipePad()
    session = BilateralSession(scene=Scene(SceneConfig(wipe_pad=pad)))
    traces = {}
    for height in heights_m:
        result = run_wipe(session, pad, height, TARGET_FORCE_N, trial_seed(height_index(height), 0))
        traces[round(height * 100, 4)] = result.forces[::10]
    return traces


def choose_checkpoint(validations: dict[str, dict]) -> str:
    """The name of the checkpoint whose closed-loop validation (``success.json`` read as a
    dict) wipes most; a tie goes to more ink erased, then to the later name in the order given
    (a later epoch has trained longer)."""
    if not validations:
        raise ValueError("no validation to choose from")

    def score(item):
        index, (_, summary) = item
        rows = summary["rollouts"]
        erased = float(np.mean([r["erased_fraction"] for r in rows])) if rows else 0.0
        return (sum(r["success"] for r in rows), round(erased, 6), index)

    return max(enumerate(validations.items()), key=score)[1][0]


def _choose(args) -> int:
    validations = {}
    for item in args.eval:
        name, _, path = item.partition("=")
        summary_path = Path(path) / "success.json"
        if not path or not summary_path.is_file():
            print(f"wipe choose: --eval {item!r}: expected NAME=EVAL_DIR with a success.json",
                  file=sys.stderr)  # fmt: skip
            return 2
        summary = json.loads(summary_path.read_text())
        if summary.get("seeds") != "validation":
            print(
                f"wipe choose: {summary_path} was not run with --validation: a choice on the "
                "evaluation's seeds would select by the figure it reports",
                file=sys.stderr,
            )
            return 2
        validations[name] = summary
    chosen = choose_checkpoint(validations)
    scores = {n: sum(r["success"] for r in v["rollouts"]) for n, v in validations.items()}
    for name, wins in scores.items():
        mark = "  <- chosen" if name == chosen else ""
        print(f"{name}: {wins}/{len(validations[name]['rollouts'])}{mark}")
    if args.json:
        write_json_atomic(args.json, {"chosen": chosen, "policy": validations[chosen]["policy"],
                                      "validation_successes": scores})  # fmt: skip
    return 0


def _report(args) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    args.out.mkdir(parents=True, exist_ok=True)
    runs = {}
    for item in args.eval:
        name, _, path = item.partition("=")
        if not path:
            raise SystemExit(f"wipe report: --eval {item!r}: expected NAME=EVAL_DIR")
        runs.setdefault(name, []).append(Path(path))
    summaries = {
        p: json.loads((p / "success.json").read_text()) for ps in runs.values() for p in ps
    }
    heights = sorted({float(h) for s in summaries.values() for h in s["by_height"]})
    operator = _operator_traces([h / 100 for h in heights]) if args.operator else {}
    fig, axes = plt.subplots(1, len(runs), figsize=(5 * len(runs), 4), sharey=True, squeeze=False)
    cmap = plt.get_cmap("viridis")
    for col, (name, paths) in enumerate(runs.items()):
        ax = axes[0, col]
        rows = [json.loads(p.read_text()) for p in sorted((paths[0] / "rollouts").glob("*.json"))]
        for i, height in enumerate(heights):
            color = cmap(i / max(1, len(heights) - 1))
            traces = [np.array(r["force_n_every_10_ticks"]) for r in rows
                      if abs(r["height_m"] * 100 - height) < 1e-6]  # fmt: skip
            if traces:
                n = min(len(t) for t in traces)
                mean = np.mean([t[:n] for t in traces], axis=0)
                ax.plot(np.arange(n) * 0.02, mean, color=color, lw=0.8, label=f"{height:+.1f} cm")
            if height in operator:
                trace = operator[height]
                ax.plot(np.arange(len(trace)) * 0.02, trace, color=color, lw=0.8, ls=":",
                        label=f"operator {height:+.1f} cm" if i == 0 else None)  # fmt: skip
        ax.axhline(3.0, color="k", ls="--", lw=0.8)
        ax.set_title(f"{name} ({paths[0].name})")
        ax.set_xlabel("time [s]")
    axes[0, 0].set_ylabel("normal force on the pad [N] (mean of the trials)")
    if axes[0, -1].get_legend_handles_labels()[0]:  # an evaluation without force traces has none
        axes[0, -1].legend(fontsize=6, ncol=2)
    fig.tight_layout()
    fig.savefig(args.out / "force_by_height.png", dpi=110)
    table = markdown_table(
        {f"{name} ({p.name})": summaries[p] for name, paths in runs.items() for p in paths}
    )
    (args.out / "table.md").write_text(table)
    print(table, end="")
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="wipe", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    op = sub.add_parser("operator", help="the operator's wipes at the 11 evaluation heights")
    op.add_argument("--trials", type=int, default=5, help="wipes per height (default 5)")
    op.add_argument(
        "--first-trial",
        type=int,
        default=0,
        help="index of the first trial (its seeds follow from it; default 0)",
    )
    op.add_argument("--json", type=Path, required=True, help="results file")
    rep = sub.add_parser("report", help="the table and the force plot of several evaluations")
    rep.add_argument("--eval", nargs="+", required=True, metavar="NAME=EVAL_DIR")
    rep.add_argument("--out", type=Path, required=True, help="report directory")
    rep.add_argument(
        "--operator",
        action="store_true",
        help="draw the operator's force at each height (dotted; its first trial's seed) beside "
        "the policies'",
    )
    cho = sub.add_parser(
        "choose",
        help="the checkpoint whose closed-loop validation (bilateral-eval --task wipe --seed 1) "
        "wipes most",
    )
    cho.add_argument(
        "--eval",
        nargs="+",
        required=True,
        metavar="NAME=EVAL_DIR",
        help="validations, oldest checkpoint first (a tie goes to the later)",
    )
    cho.add_argument("--json", type=Path, help="write the choice here")
    args = parser.parse_args(argv)
    if args.command == "operator" and not 1 <= args.trials <= 64:
        parser.error(f"--trials {args.trials}: expected 1..64")
    return {"operator": _operator, "report": _report, "choose": _choose}[args.command](args)


if __name__ == "__main__":
    sys.exit(main())
