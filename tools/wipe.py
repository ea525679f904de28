"""The force task end to end: the operator's wipes, the demonstrations, the policies' wipes in
Table I's layout (11 pad heights x trials), and the report.

    python tools/wipe.py operator --trials 5 --json OUT.json
    python tools/wipe.py collect --out DATA [--per-height 5 --val-per-height 1 --seed 0]
                                 [--heights 0 1 2 3 4]
    bilateral-train --family chunked --data DATA --config CONFIG.toml --out RUN --seed S
    python tools/wipe.py evaluate --policy RUN/best.pt --out EVAL [--trials 5 --workers 2]
                                  [--horizon-scale 1.0] [--heights CM ...] [--stiffness N/M]
    python tools/wipe.py report --eval NAME=EVAL [NAME=EVAL ...] --out REPORT

``CONFIG.toml`` sets ``[model] signals`` (bilateral, position, force-input: learning.chunked).
``evaluate`` resumes: a rollout already in ``EVAL/rollouts/`` is not run again (one of another
``--horizon-scale`` or ``--stiffness`` is refused).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout

import numpy as np  # noqa: E402

from bilateral.storage import write_json_atomic  # noqa: E402
from bilateral.wipe_task import TARGET_FORCE_N  # noqa: E402
from sim.wipe import DEMO_HEIGHTS, EVAL_HEIGHTS, force_height_slope  # noqa: E402

#: A rollout whose peak normal force stays under this never touched the pad [N].
UNTOUCHED_PEAK_N = 0.5
#: Evaluation seeds: trial t at height index i (distinct from every demonstration's seed).
EVAL_SEED_BASE = 50_000
#: Seeds of a closed-loop validation (``--validation``): disjoint from the evaluation's and
#: from every demonstration's, so a choice made on them leaves the evaluation untouched.
VALIDATION_SEED_BASE = 70_000


def trial_seed(height_index: int, trial: int, base: int = EVAL_SEED_BASE) -> int:
    return base + 100 * height_index + trial


def height_index(height: float) -> int:
    """The height's place on the evaluation's 0.5 cm grid (0 = -0.5 cm; -1 = -1 cm, 11 = 5 cm):
    the seeds of the 11 evaluation heights stay theirs, the others extend the grid."""
    return int(round((height - EVAL_HEIGHTS[0]) / 0.005))


def _rollout_name(index: int, trial: int) -> str:
    return f"h{index:02d}_t{trial}.json" if index >= 0 else f"hm{-index:02d}_t{trial}.json"


def _operator(args) -> int:
    from bilateral.session import BilateralSession
    from bilateral.wipe_task import demo_force, run_wipe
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
    summary = _summary(rows, args.trials)
    write_json_atomic(args.json, {"rollouts": rows, **summary})
    print(f"operator: {summary['success_rate']:.1%}; wrote {args.json}")
    return 0


def _collect(args) -> int:
    from bilateral.collect_wipe import collect_wipe

    heights = tuple(round(h / 100.0, 6) for h in args.heights)
    summary = collect_wipe(args.out, heights, args.per_height, args.val_per_height,
                           args.seed, progress=not args.no_progress)  # fmt: skip
    for height, cell in summary["by_height"].items():
        print(f"height {float(height) * 100:+.1f} cm: {cell['success']}/{cell['episodes']}")
    return 0


def _one(job) -> dict:
    import torch

    from learning.runner import load_policy
    from learning.wipe_rollout import run_wipe_policy

    torch.set_num_threads(1)
    policy_path, height, seed, horizon_scale, stiffness = job
    policy, state = load_policy(policy_path)
    pad = _pad(stiffness)
    return run_wipe_policy(policy, state, height, seed, pad=pad, horizon_scale=horizon_scale)


def _pad(stiffness: float | None):
    from sim.wipe import WipePad

    return WipePad() if stiffness is None else WipePad(stiffness_n_per_m=stiffness)


def _evaluate(args) -> int:
    out = args.out
    (out / "rollouts").mkdir(parents=True, exist_ok=True)
    stiffness = _pad(args.stiffness).stiffness_n_per_m
    heights = _heights(args)
    base = VALIDATION_SEED_BASE if args.validation else EVAL_SEED_BASE
    jobs, rows = [], []
    for height in heights:
        i = height_index(height)
        for t in range(args.trials):
            path = out / "rollouts" / _rollout_name(i, t)
            if path.exists():
                row = json.loads(path.read_text())
                ran = {
                    "--horizon-scale": (row.get("horizon_scale", 1.0), args.horizon_scale),
                    "--stiffness": (row.get("pad_stiffness_n_per_m", 1000.0), stiffness),
                    "--validation seeds": (row["seed"], trial_seed(i, t, base)),
                }
                for flag, (then, now) in ran.items():
                    if then != now:
                        print(f"wipe evaluate: {path} was run with {flag} {then}, not {now}: "
                              "choose another --out", file=sys.stderr)  # fmt: skip
                        return 2
                rows.append(row)
            else:
                jobs.append((path, (str(args.policy), height, trial_seed(i, t, base),
                                    args.horizon_scale, stiffness)))  # fmt: skip
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        for (path, _), row in zip(jobs, pool.map(_one, [j for _, j in jobs]), strict=True):
            write_json_atomic(path, row)
            rows.append(row)
            print(f"{path.name}: {'success' if row['success'] else 'failure'}", flush=True)
    summary = _summary(rows, args.trials, heights)
    # Each rollout's row (its force trace stays in the git-ignored rollouts/ cache).
    table = sorted(({k: v for k, v in r.items() if k != "force_n_every_10_ticks"} for r in rows),
                   key=lambda r: (r["height_m"], r["seed"]))  # fmt: skip
    write_json_atomic(out / "success.json", {"policy": str(args.policy),
                                             "seeds": "validation" if args.validation
                                             else "evaluation",
                                             "horizon_scale": args.horizon_scale,
                                             "pad_stiffness_n_per_m": stiffness, **summary,
                                             "rollouts": table})  # fmt: skip
    print(f"{args.policy}: {summary['success_rate']:.1%}; wrote {out / 'success.json'}")
    return 0


def _mean(rows: list[dict], key: str, digits: int) -> float:
    return round(float(np.mean([r[key] for r in rows])), digits) if rows else float("nan")


def _heights(args) -> tuple[float, ...]:
    """The heights of ``--heights`` [cm] in metres, or the 11 evaluation heights."""
    if not getattr(args, "heights", None):
        return EVAL_HEIGHTS
    return tuple(round(h / 100.0, 6) for h in args.heights)


def _summary(rows: list[dict], trials: int, heights=EVAL_HEIGHTS) -> dict:
    by_height = {}
    for height in heights:
        cell = [r for r in rows if abs(r["height_m"] - height) < 1e-9]
        by_height[f"{height * 100:+.1f}"] = {
            "success": sum(r["success"] for r in cell),
            "trials": len(cell),
            "mean_stroke_force_n": _mean(cell, "mean_stroke_force_n", 3),
            "rms_force_error_n": _mean(cell, "rms_force_error_n", 3),
            "no_contact_fraction": _mean(cell, "no_contact_fraction", 4),
            "peak_force_n": round(float(max(r["peak_force_n"] for r in cell)), 3),
        }
    slope = force_height_slope(
        [float(h) / 100 for h in by_height], [c["mean_stroke_force_n"] for c in by_height.values()]
    )
    return {
        "trials_per_height": trials,
        "success_rate": sum(r["success"] for r in rows) / max(1, len(rows)),
        "force_height_slope_n_per_cm": round(slope, 4),
        "by_height": by_height,
    }


def _failure_figures(rows: list[dict]) -> str:
    """Over an evaluation's rollouts: mean ink erased, rollouts over 3 F*, rollouts that never
    touch, mean RMS force error [N], mean share of the stroke without contact."""
    over = sum(r["peak_force_n"] > 3 * TARGET_FORCE_N for r in rows)
    untouched = sum(r["peak_force_n"] < UNTOUCHED_PEAK_N for r in rows)
    mean = {k: np.mean([r[k] for r in rows])
            for k in ("erased_fraction", "rms_force_error_n", "no_contact_fraction")}  # fmt: skip
    return (
        f"{mean['erased_fraction']:.2f} | {over} | {untouched} | "
        f"{mean['rms_force_error_n']:.1f} | {mean['no_contact_fraction']:.2f}"
    )


def _cell(cell: dict | None) -> str:
    return "-" if cell is None else f"{100 * cell['success'] / max(1, cell['trials']):.0f}"


def _operator_traces(heights_m) -> dict[float, np.ndarray]:
    """The operator's normal force every 10 ticks [N] at each height [m] (its first evaluation
    trial's seed, F* = 3 N as for the policies), keyed by the height in cm."""
    from bilateral.session import BilateralSession
    from bilateral.wipe_task import run_wipe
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
    columns = [f"{h:+.1f}" for h in heights]
    lines = ["| policy (seed) | " + " | ".join(columns) + " | mean | slope [N/cm] |",
             "|---" * (len(columns) + 3) + "|"]  # fmt: skip
    figures = ["", "| policy (seed) | ink erased (mean) | rollouts over 3 F* | rollouts never "
               f"touching (peak < {UNTOUCHED_PEAK_N} N) | RMS force error [N] | stroke without "
               "contact |", "|---|---|---|---|---|---|"]  # fmt: skip
    operator = _operator_traces([h / 100 for h in heights]) if args.operator else {}
    fig, axes = plt.subplots(1, len(runs), figsize=(5 * len(runs), 4), sharey=True, squeeze=False)
    cmap = plt.get_cmap("viridis")
    for col, (name, paths) in enumerate(runs.items()):
        for path in paths:
            s = summaries[path]
            cells = [_cell(s["by_height"].get(c)) for c in columns]
            lines.append(f"| {name} ({path.name}) | " + " | ".join(cells)
                         + f" | {100 * s['success_rate']:.1f} | "
                         f"{s['force_height_slope_n_per_cm']:+.2f} |")  # fmt: skip
            figures.append(f"| {name} ({path.name}) | " + _failure_figures(s["rollouts"]) + " |")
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
    lines += figures
    (args.out / "table.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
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
    col = sub.add_parser("collect", help="demonstrations at the pad heights --heights")
    col.add_argument(
        "--heights",
        type=float,
        nargs="+",
        default=[100.0 * h for h in DEMO_HEIGHTS],
        metavar="CM",
        help="pad heights of the demonstrations [cm] (default 0 1 2 3 4; each -1..5)",
    )
    col.add_argument("--out", type=Path, required=True, help="dataset directory")
    col.add_argument("--per-height", type=int, default=5, help="demonstrations per height")
    col.add_argument("--val-per-height", type=int, default=1, help="of those, validation")
    col.add_argument("--seed", type=int, default=0, help="base seed")
    col.add_argument("--no-progress", action="store_true")
    ev = sub.add_parser("evaluate", help="a policy at the 11 heights x --trials")
    ev.add_argument("--policy", type=Path, required=True, help="checkpoint")
    ev.add_argument("--out", type=Path, required=True, help="evaluation directory (resumed)")
    ev.add_argument("--trials", type=int, default=5, help="rollouts per height (default 5)")
    ev.add_argument("--workers", type=int, default=2, help="parallel rollouts (default 2)")
    ev.add_argument(
        "--heights",
        type=float,
        nargs="+",
        metavar="CM",
        help="pad heights [cm] (default: the 11 evaluation heights -0.5..4.5; each -1..5, "
        "their seeds on the same 0.5 cm grid)",
    )
    ev.add_argument(
        "--stiffness",
        type=float,
        metavar="N_PER_M",
        help="the pad's stiffness [N/m] (default 1000, the demonstrations'; 100..10000)",
    )
    ev.add_argument(
        "--horizon-scale",
        type=float,
        default=1.0,
        help="rollout length as a multiple of the checkpoint's padded demonstration length, "
        "rounded up to a 50 Hz step (default 1, as Table I's evaluation; 0.1..10)",
    )
    ev.add_argument(
        "--validation",
        action="store_true",
        help=f"roll out at the closed-loop validation seeds ({VALIDATION_SEED_BASE:,} + 100 i + t) "
        f"instead of the evaluation's ({EVAL_SEED_BASE:,} + ...): for choosing a checkpoint "
        "without touching the evaluation",
    )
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
        help="the checkpoint whose closed-loop validation (evaluate --validation) wipes most",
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
    for name in ("trials", "per_height", "workers"):
        value = getattr(args, name, None)
        if value is not None and not 1 <= value <= 64:
            parser.error(f"--{name.replace('_', '-')} {value}: expected 1..64")
    for height in getattr(args, "heights", None) or ():
        if not (math.isfinite(height) and -1.0 <= height <= 5.0):
            parser.error(f"--heights {height}: expected -1..5 cm")
    stiffness = getattr(args, "stiffness", None)
    if stiffness is not None and not (math.isfinite(stiffness) and 100 <= stiffness <= 10_000):
        parser.error(f"--stiffness {stiffness}: expected 100..10000 N/m")
    scale = getattr(args, "horizon_scale", 1.0)
    if not (math.isfinite(scale) and 0.1 <= scale <= 10.0):
        parser.error(f"--horizon-scale {scale}: expected 0.1..10")
    return {"operator": _operator, "collect": _collect, "evaluate": _evaluate,
            "report": _report, "choose": _choose}[args.command](args)  # fmt: skip


if __name__ == "__main__":
    sys.exit(main())
