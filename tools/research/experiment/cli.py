"""The command line of the experiment tool: ``python tools/research/reproduce_table1.py``.
Bad input (a flag, a recipe, a study file, or what a stage finds on disk) exits 2 with a message
naming it; a spent wall budget exits 3; SIGINT 130."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from bilateral.storage import process_alive
from tools.research.experiment import ExperimentError
from tools.research.experiment.configs import expected_config
from tools.research.experiment.protocol import Protocol
from tools.research.experiment.provenance import Budget, BudgetSpent, Manifest, log
from tools.research.experiment.recipes import RecipeError, load_recipe, recipe_names, recipe_path
from tools.research.experiment.report import write_report
from tools.research.experiment.runs import finished_runs, report_unfinished
from tools.research.experiment.schedule import stage_train
from tools.research.experiment.stages import (
    stage_attribution,
    stage_collect,
    stage_ensemble,
    stage_eval,
    stage_select,
)
from tools.research.experiment.studies import ENCODERS, STUDIES

CHECKPOINTS = ("last", "best", "average")


def check_flags(args: argparse.Namespace) -> str | None:
    """What is wrong with flags that parsed (ranges, combinations, files), or None; the same
    checks for the command line and a recipe."""
    from bilateral.task import SEGMENTS

    if not set(args.flow_through) <= set(SEGMENTS[:-1]):
        return (
            f"--flow-through {' '.join(map(str, args.flow_through))}: expected segments of "
            f"{' '.join(SEGMENTS[:-1])}"
        )
    if args.checkpoint not in CHECKPOINTS:
        return f"--checkpoint {args.checkpoint!r}: expected one of {' '.join(CHECKPOINTS)}"
    if not args.seeds:
        return "--seeds: expected at least one seed"
    if args.epochs is not None and (len(args.epochs) not in (1, 2) or min(args.epochs) < 0):
        return (
            "--epochs takes one number >= 0 (every model) or two (CNN+MLP, spatial softmax), "
            f"got {' '.join(map(str, args.epochs))}"
        )
    if args.train_minutes is not None and min(args.train_minutes) < 0:
        return f"--train-minutes must be >= 0 (0: no limit), got {args.train_minutes}"
    if args.trials < 1 or args.workers < 1 or args.parallel < 1 or args.threads < 1:
        return "--trials, --workers, --parallel and --threads must be >= 1"
    if args.average_last < 1:
        return f"--average-last must be >= 1, got {args.average_last}"
    if args.validation_trials < 1:
        return "--validation-trials must be >= 1"
    if args.validation_seed is not None and args.validation_seed == args.eval_seed:
        return (
            f"--validation-seed {args.validation_seed} is the evaluation's seed: the choice "
            "would see the rollouts it is judged by; pick another (e.g. 1000)"
        )
    if not 0.0 <= args.detour_probability <= 1.0:
        return f"--detour-probability must be in [0, 1], got {args.detour_probability}"
    if args.per_position is not None and args.per_position < 2:
        return "--per-position must be >= 2 (one validation demonstration per position)"
    if args.config is not None:
        if len(args.config) not in (1, 2):
            return (
                "--config takes one TOML (every model) or two (CNN+MLP, spatial softmax), "
                f"got {len(args.config)}"
            )
        for toml in args.config:
            if not toml.is_file():
                return f"--config {toml}: no such file"
    return None


def build_parser() -> argparse.ArgumentParser:
    """The command line's parser; a recipe's values become its defaults (parse)."""
    from bilateral.collect import add_detour_argument, add_flow_through_argument
    from learning.config import PRESETS

    parser = argparse.ArgumentParser(
        prog="reproduce_table1",
        description="The paper's Table I protocol end to end (collect, train 4 models x seeds, "
        "evaluate 11 x 5, attribution, report); resumable.",
    )
    parser.add_argument("--out", type=Path, required=True, help="experiment directory")
    recipes = " ".join(recipe_names())
    parser.add_argument(
        "--recipe",
        metavar="NAME|FILE",
        help="take the protocol's settings from a recipe (a TOML file, or the name of one in "
        f"tools/research/recipes: {recipes}); a flag given as well overrides the recipe's value. "
        "recon_800 is the project's recipe (README: Where the goal stands): flowing "
        "demonstrations, reconstruction loss, gradient clip, float32 encoder, the tail "
        "average, CNN+MLP 600 epochs with a 64-wide LSTM and CNN+spatial softmax 800 with the "
        "preset's 96, no wall budget",
    )
    parser.add_argument(
        "--study",
        choices=tuple(STUDIES),
        default="table1",
        help="the models: table1 (the paper's four, default) or open-questions (image input "
        "at some layers only, random temporal clipping, image shift, input-noise space and "
        "scale, the first frame held; CNN+MLP, "
        "plus the second-half mask and 300 epochs on CNN+spatial softmax)",
    )
    parser.add_argument(
        "--variants",
        nargs="+",
        metavar="NAME",
        help="only these models of the study (default all; names as in OUT/runs without -s<seed>: "
        + "; ".join(f"{k}: {' '.join(v.name for v in vs)}" for k, vs in STUDIES.items())
        + ")",
    )
    parser.add_argument(
        "--data",
        type=Path,
        help="use the demonstrations of this directory (with summary.json; e.g. "
        "results/table1/data) instead of collecting OUT/data",
    )
    parser.add_argument(
        "--reuse",
        type=Path,
        help="experiment directory whose finished runs of the same name, configuration and "
        "dataset are copied instead of retrained (e.g. results/table1 for the open questions' "
        "w/ and w/o rows)",
    )
    parser.add_argument(
        "--preset",
        choices=PRESETS,
        default="table1",
        help="model/training sizes: table1 (CPU reproduction, default) or paper (GPU)",
    )
    parser.add_argument(
        "--config",
        type=Path,
        nargs="+",
        metavar="FILE",
        help="TOML overriding the preset: one for every model, or two for CNN+MLP and CNN+spatial "
        "softmax (default: the preset's own settings)",
    )
    parser.add_argument(
        "--seeds", type=int, nargs="+", default=[0, 1], help="training seeds (default 0 1)"
    )
    parser.add_argument(
        "--epochs",
        type=int,
        nargs="+",
        metavar="N",
        help="epochs per training: one number for every model, or two for CNN+MLP and "
        "CNN+spatial softmax (default: the preset's; 0 = the preset's); raised on an --out "
        "whose runs are finished, they are resumed from their last.pt to it (the evaluation "
        "then reports the longer schedule)",
    )
    parser.add_argument(
        "--train-minutes",
        type=float,
        nargs=2,
        metavar=("MLP", "SS"),
        help="wall budget per training [min] for CNN+MLP and CNN+spatial softmax "
        "(default 0 55 for table1, as in results/table1; no limit for paper); 0 = no limit",
    )
    parser.add_argument(
        "--checkpoint",
        choices=CHECKPOINTS,
        default="last",
        help="checkpoint of each run to evaluate, fixed before evaluating: last (default), "
        "best (validation MSE) or average (the weights of the newest --average-last kept "
        "checkpoints averaged, bilateral-average; needs [train] keep_every > 0 in --config)",
    )
    parser.add_argument(
        "--average-last",
        type=int,
        default=5,
        metavar="N",
        help="with --checkpoint average: how many kept checkpoints (default 5)",
    )
    parser.add_argument("--trials", type=int, default=5, help="trials per position (default 5)")
    small = parser.add_argument_group(
        "smaller runs (departing from the paper's protocol; for tests and quick looks)"
    )
    small.add_argument(
        "--positions", type=float, nargs="+", help="demonstration positions (default 0 1 2 3 4)"
    )
    small.add_argument(
        "--per-position",
        type=int,
        help="demonstrations per position, one of them validation (default 5)",
    )
    small.add_argument(
        "--eval-positions", type=float, nargs="+", help="evaluation positions (default the 11)"
    )
    parser.add_argument("--eval-seed", type=int, default=0, help="base seed of the perturbations")
    parser.add_argument(
        "--validation-seed",
        type=int,
        help="choose among each model's training seeds by closed-loop validation at the "
        "training positions with this perturbation seed (stage select, bilateral-select; "
        "e.g. 1000; must differ from --eval-seed; default: no selection, as in the paper)",
    )
    parser.add_argument(
        "--ensemble",
        action="store_true",
        help="also evaluate, per model, the ensemble of all its finished seeds (stage "
        "ensemble, learning/ensemble.py: the uniform mean of their commands, each member with "
        "its own LSTM state) at the same positions, trials and --eval-seed; written to "
        "OUT/ensembles/ and reported as a separate recipe, not as a Table I cell",
    )
    parser.add_argument(
        "--validation-trials",
        type=int,
        default=5,
        help="validation trials per training position (default 5)",
    )
    add_flow_through_argument(
        parser,
        "collect demonstrations whose operator passes the end of these segments without "
        "stopping (bilateral-collect --flow-through; default none, the paper-protocol runs; "
        "'approach': no rest above the object before the descent); --data must match",
    )
    add_detour_argument(parser)
    parser.add_argument("--workers", type=int, default=2, help="evaluation processes")
    parser.add_argument("--parallel", type=int, default=2, help="trainings at a time")
    parser.add_argument("--threads", type=int, default=1, help="torch threads per training")
    parser.add_argument(
        "--budget-minutes",
        type=float,
        help="wall budget of this invocation: after it no new training seed is begun (the "
        "models of a seed already begun are finished) and no new stage starts; run again to "
        "resume",
    )
    parser.add_argument(
        "--stages",
        nargs="+",
        choices=("collect", "train", "select", "eval", "ensemble", "attribution", "report"),
        default=["collect", "train", "select", "eval", "ensemble", "attribution", "report"],
        help="stages to run (default all, in order; select only with --validation-seed, "
        "ensemble only with --ensemble)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    return parser


def parse(argv: list[str] | None = None) -> tuple[argparse.Namespace, Protocol]:
    """The command line (and its ``--recipe``) as flags and the Protocol they ask for; a bad
    flag or recipe exits with status 2 and a message naming it."""
    parser = build_parser()
    argv = sys.argv[1:] if argv is None else argv
    pre = argparse.ArgumentParser(add_help=False)
    pre.add_argument("--recipe")
    pre.add_argument("--out")
    known, _ = pre.parse_known_args(argv)
    recipe_file = None
    if known.recipe is not None:
        try:
            recipe_file = recipe_path(known.recipe).resolve()
            recipe = load_recipe(recipe_file)
        except RecipeError as exc:
            parser.exit(2, f"reproduce_table1: error: {exc}\n")
        # The recipe's values become the flags' defaults, so a flag given beside it wins. Each
        # passes the flags' checker on its own first, so that an error names its field.
        for key, (written, value) in recipe.items():
            alone = build_parser()
            alone.set_defaults(**{key: value})
            problem = check_flags(alone.parse_args(["--out", known.out or "."]))
            if problem:
                parser.exit(
                    2, f"reproduce_table1: error: {recipe_file}: {key} = {written!r}: {problem}\n"
                )
        parser.set_defaults(**{key: value for key, (_, value) in recipe.items()})
    args = parser.parse_args(argv)
    problem = check_flags(args)
    if problem:
        parser.error(problem)
    from sim.scene import PositionError, grid_to_xy

    try:
        for p in (args.positions or []) + (args.eval_positions or []):
            grid_to_xy(p)
    except PositionError as exc:
        parser.error(str(exc))
    names = {v.name for v in STUDIES[args.study]}
    if args.variants and not set(args.variants) <= names:
        parser.error(
            f"--variants: {sorted(set(args.variants) - names)} not in study {args.study} "
            f"({' '.join(sorted(names))})"
        )
    if args.data is not None and not (args.data / "summary.json").is_file():
        parser.exit(2, f"reproduce_table1: error: --data {args.data}: no summary.json there\n")
    if args.reuse is not None and not (args.reuse / "manifest.json").is_file():
        parser.exit(2, f"reproduce_table1: error: --reuse {args.reuse}: no manifest.json there\n")
    minutes = None
    if args.train_minutes is not None:
        minutes = {
            "mlp": args.train_minutes[0] or None,
            "spatial-softmax": args.train_minutes[1] or None,
        }
    elif args.preset != "table1":
        minutes = {}
    proto = Protocol(
        study=args.study,
        only=tuple(args.variants) if args.variants else None,
        data=str(args.data.resolve()) if args.data else None,
        reuse=str(args.reuse.resolve()) if args.reuse else None,
        preset=args.preset,
        seeds=tuple(args.seeds),
        epochs=dict(zip(ENCODERS, [e or None for e in (args.epochs * 2)[:2]], strict=True))
        if args.epochs
        else {},
        recipe=str(recipe_file) if recipe_file else None,
        config=dict(zip(ENCODERS, [str(c.resolve()) for c in (args.config * 2)[:2]], strict=True))
        if args.config
        else {},
        checkpoint=args.checkpoint,
        average_last=args.average_last,
        eval_positions=tuple(args.eval_positions) if args.eval_positions else None,
        eval_trials=args.trials,
        eval_seed=args.eval_seed,
        validation_seed=args.validation_seed,
        validation_trials=args.validation_trials,
        ensemble=args.ensemble,
        flow_through=tuple(args.flow_through),
        detour_probability=args.detour_probability,
        workers=args.workers,
        parallel=args.parallel,
        threads=args.threads,
    )
    if minutes is not None:
        proto.train_minutes = minutes
    if args.positions:
        proto.positions = tuple(args.positions)
    if args.per_position:
        proto.per_position = args.per_position
    return args, proto


def main(argv: list[str] | None = None) -> int:
    args, proto = parse(argv)
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    lock = out / ".lock"
    if lock.exists():
        try:
            other = int(lock.read_text())
        except ValueError:
            other = 0
        if other and other != os.getpid() and process_alive(other):
            print(f"reproduce_table1: error: {out} is in use by process {other}", file=sys.stderr)
            return 2
    lock.write_text(str(os.getpid()))
    try:
        return run_stages(args, proto, out)
    except ExperimentError as exc:  # what the stages find on disk: exit 2, as for flags
        print(f"reproduce_table1: error: {exc}", file=sys.stderr)
        return 2
    finally:
        lock.unlink(missing_ok=True)


def run_stages(args, proto: Protocol, out: Path) -> int:
    manifest = Manifest(out / "manifest.json", proto)
    budget = Budget(args.budget_minutes)
    # Collecting alone needs no runs (and is not refused for runs longer than asked).
    runs = finished_runs(out, proto) if set(args.stages) - {"collect"} else []
    if proto.checkpoint == "average" and {"train", "eval"} & set(args.stages):
        for variant in proto.variants():  # before hours of training without kept weights
            if not expected_config(out, proto, variant, proto.seeds[0])["train"]["keep_every"]:
                raise ExperimentError(
                    f"--checkpoint average: {variant.name} keeps no "
                    "checkpoints; set [train] keep_every > 0 in --config"
                )
    try:
        if "collect" in args.stages:
            budget.check("collect")
            summary = stage_collect(out, proto, manifest, not args.no_progress)
            manifest.data["dataset"] = summary
            manifest.save()
        if "train" in args.stages:
            runs = stage_train(out, proto, manifest, budget)
        elif {"select", "eval", "ensemble", "attribution", "report"} & set(args.stages):
            report_unfinished(out, proto, runs)
        if "select" in args.stages and proto.validation_seed is not None:
            budget.check("select")
            stage_select(out, proto, runs, manifest, not args.no_progress)
        if "eval" in args.stages:
            budget.check("eval")
            stage_eval(out, proto, runs, manifest, not args.no_progress)
        if "ensemble" in args.stages and proto.ensemble:
            budget.check("ensemble")
            stage_ensemble(out, proto, runs, manifest, not args.no_progress)
        if "attribution" in args.stages:
            budget.check("attribution")
            stage_attribution(out, proto, runs, manifest)
        if "report" in args.stages:
            write_report(out, proto, runs, manifest)
            log(f"report: {out / 'report.md'}")
    except BudgetSpent as exc:
        log(f"wall budget spent before stage {exc}; run the same command again to resume")
        return 3
    except KeyboardInterrupt:
        log("interrupted; run the same command again to resume")
        return 130
    print((out / "success.md").read_text() if (out / "success.md").exists() else "")
    return 0


if __name__ == "__main__":
    sys.exit(main())
