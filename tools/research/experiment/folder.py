"""Run the stages of a pre-registered results folder (``results/NAME``): train, snapshot,
average, eval, validate, logs.

One script for every folder, with the folder, variant, seeds and epochs as flags, so a new
folder's ``scripts/run.sh`` is one line that calls it (folders whose scripts ran before this
tool keep them: each is the record of what ran). Its command line is
``python tools/research/results_folder.py``.

Stages, in the order a folder runs them:

- ``train``: ``tools/research/reproduce_table1.py --stages train`` for the variant and seeds,
  two one-thread trainings side by side by default; a run that has no ``last.pt`` is first
  restored from the folder's ``resume/`` (a fresh machine continuing a killed session).
- ``snapshot``: copy what an exact resume needs (``last.pt``, ``log.csv``, ``train.log`` and
  the tail checkpoints) into ``resume/`` (not committed: see .gitignore).
- ``average``: the recipe's tail average (the last ``--tail`` epochs every ``--every``,
  ``bilateral-average``) of each run to ``models/VARIANT-sSEED-eEPOCHS.pt`` and their object
  ratio (``tools/research/image_reliance.py``) to ``object_ratio/prediction_eEPOCHS.json``;
  commit both before ``eval``.
- ``eval``: Table I's 11 positions x ``--trials`` at ``--eval-seed`` (``bilateral-eval``)
  into ``table1_eEPOCHS`` (``table1_eEPOCHS_evalSEED`` at a seed other than 0), then
  ``tools/research/failure_classes.py`` and ``tools/research/reach_error.py`` on the
  rollouts. Refused until the averages and their object ratio are committed, so the rollouts
  cannot be seen before the rollout-free figures are on record.
- ``validate``: the averages at the training positions (``bilateral-select``).
- ``logs``: copy each run's ``log.csv`` and ``train.log`` to ``train_logs/RUN-log.csv`` and
  ``train_logs/RUN-train.log``.

The folder's ``README.md`` (the pre-registration) must be committed before ``train``.
``--dry-run`` prints the commands without running them. Run from the repository root.

    python tools/research/results_folder.py train --folder results/mlp64_wo_fresh \\
        --variant mlp-wo --seeds 16 17 --epochs 600
"""

from __future__ import annotations

import argparse
import shlex
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, fields
from pathlib import Path

from tools.research.experiment import ExperimentError

STAGES = ("train", "snapshot", "average", "eval", "validate", "logs")
RESUME_FILES = ("last.pt", "log.csv", "train.log")


class FolderError(ExperimentError):
    """A stage cannot run: the message names the file and what is expected."""


@dataclass(frozen=True)
class Folder:
    """One results folder's experiment: where it lives and what it trains."""

    folder: Path
    variant: str
    seeds: tuple[int, ...]
    epochs: int
    recipe: str = "recon_800"
    data: Path = Path("runs/table1_flow/data")
    runs_out: Path | None = None
    tail: int = 40
    every: int = 10
    parallel: int = 2
    workers: int = 2
    eval_seed: int = 0
    trials: int = 5

    @property
    def out(self) -> Path:
        """The tool's output directory (under the ignored runs/ by default)."""
        return self.runs_out or Path("runs") / self.folder.name

    def run_dir(self, seed: int) -> Path:
        return self.out / "runs" / self.run_name(seed)

    def run_name(self, seed: int) -> str:
        return f"{self.variant}-s{seed}"

    def model(self, seed: int) -> Path:
        return self.folder / "models" / f"{self.run_name(seed)}-e{self.epochs}.pt"

    @property
    def tail_epochs(self) -> list[int]:
        """The epochs the tail average takes: the last ``tail`` epochs every ``every``."""
        return list(range(self.epochs - self.tail, self.epochs + 1, self.every))

    @property
    def eval_suffix(self) -> str:
        """What names this evaluation's outputs: ``eEPOCHS`` at evaluation seed 0, with
        ``_evalSEED`` after it at another seed (so one seed's table never overwrites another's)."""
        return f"e{self.epochs}" + (f"_eval{self.eval_seed}" if self.eval_seed else "")

    @property
    def object_ratio(self) -> Path:
        return self.folder / "object_ratio" / f"prediction_e{self.epochs}.json"


def _log(message: str) -> None:
    print(f"[{time.strftime('%H:%M:%S', time.gmtime())}] {message}", flush=True)


def _committed(path: Path) -> bool:
    result = subprocess.run(
        ["git", "ls-files", "--error-unmatch", str(path)], capture_output=True, check=False
    )
    return result.returncode == 0


def _script(name: str) -> str:
    """A console script of this environment (beside its python), else ``name`` on PATH."""
    beside = Path(sys.executable).parent / name
    return str(beside) if beside.is_file() else name


def _run(cmd: list[str], dry_run: bool) -> None:
    print("+ " + shlex.join(cmd), flush=True)
    if not dry_run:
        subprocess.run(cmd, check=True)


def _require_models(f: Folder) -> None:
    for seed in f.seeds:
        if not f.model(seed).is_file():
            raise FolderError(f"{f.model(seed)} missing: run the average stage first")


def restore(f: Folder, dry_run: bool) -> list[Path]:
    """Copy ``resume/RUN`` back into each run directory that has no ``last.pt``."""
    restored = []
    for seed in f.seeds:
        run, saved = f.run_dir(seed), f.folder / "resume" / f.run_name(seed)
        if not (run / "last.pt").is_file() and (saved / "last.pt").is_file():
            print(f"restore {run} from {saved}", flush=True)
            restored.append(run)
            if not dry_run:
                run.mkdir(parents=True, exist_ok=True)
                for item in saved.iterdir():
                    shutil.copy2(item, run / item.name)
    return restored


def train(f: Folder, dry_run: bool) -> None:
    readme = f.folder / "README.md"
    if not _committed(readme):
        raise FolderError(f"{readme} is not committed: pre-register the folder before training")
    restore(f, dry_run)
    _run(
        [
            sys.executable,
            "tools/research/reproduce_table1.py",
            "--out",
            str(f.out),
            "--data",
            str(f.data),
            "--recipe",
            f.recipe,
            "--variants",
            f.variant,
            "--seeds",
            *map(str, f.seeds),
            "--parallel",
            str(f.parallel),
            "--threads",
            "1",
            "--stages",
            "train",
            "--no-progress",
        ],
        dry_run,
    )


def snapshot(f: Folder, dry_run: bool) -> None:
    for seed in f.seeds:
        run, saved = f.run_dir(seed), f.folder / "resume" / f.run_name(seed)
        if not (run / "last.pt").is_file():
            print(f"{run}: no last.pt yet, nothing to keep", flush=True)
            continue
        names = list(RESUME_FILES) + [f"epoch_{e:04d}.pt" for e in f.tail_epochs]
        present = [name for name in names if (run / name).is_file()]
        print(f"{run} -> {saved}: {', '.join(present)}", flush=True)
        if dry_run:
            continue
        # Copy into a fresh sibling first, so a kill mid-copy leaves the last snapshot whole.
        staging = saved.with_name(saved.name + ".new")
        shutil.rmtree(staging, ignore_errors=True)
        staging.mkdir(parents=True)
        for name in present:
            shutil.copy2(run / name, staging / name)
        shutil.rmtree(saved, ignore_errors=True)
        staging.rename(saved)


def average(f: Folder, dry_run: bool) -> None:
    for seed in f.seeds:
        if f.model(seed).is_file():
            print(f"{f.model(seed)} exists, kept", flush=True)
            continue
        tail = [f.run_dir(seed) / f"epoch_{e:04d}.pt" for e in f.tail_epochs]
        missing = [str(p) for p in tail if not p.is_file()]
        if missing:
            raise FolderError(f"tail checkpoints missing (train to {f.epochs} first): {missing}")
        if not dry_run:
            f.model(seed).parent.mkdir(parents=True, exist_ok=True)
        _run(
            [
                _script("bilateral-average"),
                "--policy",
                *map(str, tail),
                "--out",
                str(f.model(seed)),
            ],
            dry_run,
        )
    if f.object_ratio.is_file():
        print(f"{f.object_ratio} exists, kept", flush=True)
        return
    if not dry_run:
        f.object_ratio.parent.mkdir(parents=True, exist_ok=True)
    _run(
        [
            sys.executable,
            "tools/research/image_reliance.py",
            "--data",
            str(f.data),
            "--policy",
            *(str(f.model(s)) for s in f.seeds),
            "--json",
            str(f.object_ratio),
        ],
        dry_run,
    )
    print(f"commit {f.folder}/models and {f.object_ratio} before the eval stage", flush=True)


def evaluate(f: Folder, dry_run: bool) -> None:
    _require_models(f)
    for path in [*(f.model(s) for s in f.seeds), f.object_ratio]:
        if not _committed(path):
            raise FolderError(f"{path} is not committed: commit it before the rollouts")
    table = f.folder / f"table1_{f.eval_suffix}"
    _run(
        [
            _script("bilateral-eval"),
            "--policy",
            *(str(f.model(s)) for s in f.seeds),
            "--seed",
            str(f.eval_seed),
            "--trials",
            str(f.trials),
            "--workers",
            str(f.workers),
            "--resume",
            "--no-progress",
            "--out",
            str(table),
        ],
        dry_run,
    )
    with tempfile.TemporaryDirectory() as tmp:
        # The diagnostics name each run by its directory: give the rollouts the models' names.
        named = [Path(tmp) / f.model(s).stem for s in f.seeds]
        if not dry_run:
            for index, target in enumerate(named):
                shutil.copytree(table / "rollouts" / f"model{index}", target)
        classes = f.folder / f"failure_classes_{f.eval_suffix}.json"
        if not dry_run:
            classes.unlink(missing_ok=True)
        _run(
            [
                sys.executable,
                "tools/research/failure_classes.py",
                *map(str, named),
                "--json",
                str(classes),
            ],
            dry_run,
        )
        _run(
            [
                sys.executable,
                "tools/research/reach_error.py",
                *map(str, named),
                "--out",
                str(f.folder / "reach_error" / f.eval_suffix),
                "--force",
            ],
            dry_run,
        )


def validate(f: Folder, dry_run: bool) -> None:
    _require_models(f)
    out = f.folder / "validation"
    cmd = [
        _script("bilateral-select"),
        "--out",
        str(out),
        "--workers",
        str(f.workers),
        "--resume",
        "--no-progress",
        "--policy",
        *(str(f.model(s)) for s in f.seeds),
    ]
    print("+ " + shlex.join(cmd), flush=True)
    if dry_run:
        return
    out.mkdir(parents=True, exist_ok=True)
    result = subprocess.run(cmd, check=True, capture_output=True, text=True)
    sys.stdout.write(result.stdout)
    lines = result.stdout.strip().splitlines()
    (out / "chosen.txt").write_text((lines[-1] if lines else "") + "\n")


def logs(f: Folder, dry_run: bool) -> None:
    target = f.folder / "train_logs"
    for seed in f.seeds:
        for name, suffix in (("log.csv", "log.csv"), ("train.log", "train.log")):
            source = f.run_dir(seed) / name
            if not source.is_file():
                raise FolderError(f"{source} missing: nothing trained for seed {seed}")
            dest = target / f"{f.run_name(seed)}-{suffix}"
            print(f"{source} -> {dest}", flush=True)
            if not dry_run:
                target.mkdir(parents=True, exist_ok=True)
                shutil.copy2(source, dest)


RUNNERS = {
    "train": train,
    "snapshot": snapshot,
    "average": average,
    "eval": evaluate,
    "validate": validate,
    "logs": logs,
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="Stages: " + ", ".join(STAGES) + " (see the module docstring).",
    )
    parser.add_argument("stage", choices=STAGES, help="what to run")
    parser.add_argument("--folder", type=Path, required=True, help="results/NAME")
    parser.add_argument("--variant", required=True, help="mlp-w, mlp-wo, ss-w or ss-wo")
    parser.add_argument("--seeds", type=int, nargs="+", required=True, help="training seeds")
    parser.add_argument("--epochs", type=int, required=True, help="epochs trained and averaged")
    parser.add_argument("--recipe", default="recon_800", help="reproduce_table1 --recipe")
    parser.add_argument(
        "--data",
        type=Path,
        default=Path("runs/table1_flow/data"),
        help="dataset directory (default: runs/table1_flow/data)",
    )
    parser.add_argument("--runs-out", type=Path, help="training output (default: runs/NAME)")
    parser.add_argument("--tail", type=int, default=40, help="tail-average span [epochs]")
    parser.add_argument("--every", type=int, default=10, help="tail-average stride [epochs]")
    parser.add_argument("--parallel", type=int, default=2, help="trainings side by side")
    parser.add_argument("--workers", type=int, default=2, help="rollout workers")
    parser.add_argument("--eval-seed", type=int, default=0, help="perturbation seed of eval")
    parser.add_argument("--trials", type=int, default=5, help="trials per position")
    parser.add_argument("--dry-run", action="store_true", help="print the commands only")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    errors = []
    if args.folder.parent.name != "results":
        errors.append(f"--folder {args.folder}: expected results/NAME")
    if args.variant not in ("mlp-w", "mlp-wo", "ss-w", "ss-wo"):
        errors.append(f"--variant {args.variant}: expected mlp-w, mlp-wo, ss-w or ss-wo")
    if len(set(args.seeds)) != len(args.seeds):
        errors.append(f"--seeds {args.seeds}: each seed once")
    if not 0 <= args.tail <= args.epochs or args.every < 1 or args.tail % args.every:
        errors.append(
            f"--tail {args.tail} --every {args.every}: expected 0 <= tail <= --epochs "
            f"({args.epochs}) and tail a multiple of every"
        )
    if errors:
        print("results_folder: " + "; ".join(errors), file=sys.stderr)
        return 2
    # The flags are named as the fields: the folder is the parsed flags, seeds as a tuple.
    values = {field.name: getattr(args, field.name) for field in fields(Folder)}
    folder = Folder(**(values | {"seeds": tuple(args.seeds)}))
    if not folder.folder.is_dir():
        print(f"results_folder: {folder.folder} does not exist (pre-register it)", file=sys.stderr)
        return 2
    _log(f"{args.stage} {folder.folder} ({folder.variant}, seeds {list(folder.seeds)})")
    try:
        RUNNERS[args.stage](folder, args.dry_run)
    except FolderError as error:
        print(f"results_folder: {error}", file=sys.stderr)
        return 2
    except subprocess.CalledProcessError as error:
        print(
            f"results_folder: {shlex.join(map(str, error.cmd))} exited {error.returncode}",
            file=sys.stderr,
        )
        return 1
    _log(f"{args.stage} done")
    return 0


if __name__ == "__main__":
    sys.exit(main())
