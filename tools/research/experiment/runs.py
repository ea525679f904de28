"""The trainings of a protocol and their state on disk: which are finished, which checkpoint is
evaluated, progress lines, and runs reused from another experiment."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from tools.research.experiment import ExperimentError
from tools.research.experiment.configs import expected_config, without_speed_fields
from tools.research.experiment.protocol import Protocol
from tools.research.experiment.provenance import Manifest, log
from tools.research.experiment.studies import Variant


def reuse_runs(out: Path, proto: Protocol, jobs: list, manifest: Manifest) -> None:
    """Copy finished runs of ``proto.reuse`` that this study needs: same name, same
    configuration, trained on a dataset with the same summary. Anything else is trained."""
    import shutil

    from learning.config import Config

    src_root = Path(proto.reuse)
    src_data = json.loads((src_root / "manifest.json").read_text()).get("protocol", {})
    src_summary = Path(src_data.get("data") or src_root / "data") / "summary.json"
    ours = proto.data_dir(out) / "summary.json"
    if not (src_summary.exists() and ours.exists()):
        raise ExperimentError(f"--reuse {src_root}: no dataset summary")
    same_data = json.loads(src_summary.read_text()) == json.loads(ours.read_text())
    for variant, seed in jobs:
        name = proto.run_name(variant, seed)
        src, dst = src_root / "runs" / name, out / "runs" / name
        if dst.exists() or not (src / "done.json").exists():
            continue
        # Fields added since that run was trained take their defaults (off = the same training).
        config = Config.from_dict(json.loads((src / "config.json").read_text()), str(src))
        config = json.loads(json.dumps(config.to_dict()))
        if not same_data or without_speed_fields(config) != without_speed_fields(
            expected_config(out, proto, variant, seed)
        ):
            log(f"train: {src} differs from {name} (data or configuration); not reused")
            continue
        shutil.copytree(src, dst)
        (dst / "REUSED_FROM.txt").write_text(f"{src.resolve()}\n")
        manifest.data.setdefault("reused", {})[name] = str(src)
        manifest.save()
        log(f"train: {name} reused from {src}")


def training_jobs(proto: Protocol) -> list[tuple[Variant, int]]:
    """The (variant, seed) trainings in the order they are begun: seed-major (all models of
    the first seed first), then by budget group, and within a group the spatial-softmax models
    first. They take about 2.5x as long per epoch as CNN+MLP at the CPU presets, so with
    ``--parallel 2`` the CNN+MLP trainings fill the other lane instead of a spatial-softmax
    training starting alone at the end (results/table1_recon, in the old table order: the
    second seed's spatial-softmax training would have begun alone after four CNN+MLP ones,
    about 25 minutes later than longest-first; it was re-scheduled by hand)."""
    variants = proto.variants()
    groups = list(dict.fromkeys(v.group for v in variants))
    ordered = sorted(
        variants, key=lambda v: (groups.index(v.group), v.encoder != "spatial-softmax")
    )
    return [(v, s) for s in proto.seeds for v in ordered]


def is_finished(out: Path, proto: Protocol, job: tuple[Variant, int]) -> bool:
    """Whether a run's training is finished for this protocol: its ``done.json`` exists and
    it was trained for the epochs the protocol asks. A finished run asked for more
    (``--epochs`` raised on the same ``--out``) is not: the train stage resumes its last.pt,
    which with a constant learning rate continues exactly into the longer schedule, and no
    other stage uses it before. Fewer epochs than a finished run's cannot be had from it: an
    error, with nothing changed."""
    run = run_dir(out, proto, job)
    if not (run / "done.json").exists():
        return False
    asked = expected_config(out, proto, *job)["train"]["epochs"]
    trained_for = json.loads((run / "config.json").read_text())["train"]["epochs"]
    if asked < trained_for:
        raise ExperimentError(
            f"{run}: trained for {trained_for} epochs, the protocol "
            f"asks for {asked}; a finished run cannot be shortened: use another --out, or "
            f"--epochs {trained_for}"
        )
    return asked == trained_for


def finished_runs(out: Path, proto: Protocol) -> list[Path]:
    """Runs with a finished training (:func:`_finished`), in table order (variant-major,
    then seed)."""
    return [run_dir(out, proto, job) for job in table_jobs(proto) if is_finished(out, proto, job)]


def table_jobs(proto: Protocol) -> list[tuple[Variant, int]]:
    """Every (variant, seed) of the protocol in table order (variant-major, then seed)."""
    return [(v, s) for v in proto.variants() for s in proto.seeds]


def report_unfinished(out: Path, proto: Protocol, runs: list[Path]) -> None:
    """Without the train stage the later stages use the finished runs only: say which of
    the protocol's runs are left out and why, and refuse when none is left."""
    for job in table_jobs(proto):
        run = run_dir(out, proto, job)
        if run in runs:
            continue
        if (run / "done.json").exists():
            trained_for = json.loads((run / "config.json").read_text())["train"]["epochs"]
            asked = expected_config(out, proto, *job)["train"]["epochs"]
            why = f"trained for {trained_for} epochs, the protocol asks for {asked}"
        else:
            why = "its training is not finished" if run.exists() else "not trained"
        log(f"{run.name} left out: {why}; run --stages train to train it")
    if not runs:
        raise ExperimentError(
            f"{out}: no run is trained for this protocol; run --stages train first"
        )


def run_dir(out: Path, proto: Protocol, job) -> Path:
    return out / "runs" / proto.run_name(*job)


def run_history(run: Path) -> list[dict]:
    path = run / "log.csv"
    if not path.exists():
        return []
    import csv

    with path.open() as f:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(f)]


def training_progress(run: Path, epochs: int, window: int = 10, budget_minutes: float = 0.0) -> str:
    """``NAME epoch N/EPOCHS`` and, once an epoch is logged, the time left at the median
    seconds per epoch of the newest ``window`` epochs, so that the estimate follows the
    current speed (a resumed process's first epoch includes the encoder's compilation). With a
    wall budget per training (``--train-minutes``, 0 = none) that ends the run sooner, the
    budget's time left instead (the logged epochs' seconds count against it)."""
    history = run_history(run)
    line = f"{run.name} epoch {len(history)}/{epochs}"
    if history and len(history) < epochs:
        per_epoch = float(np.median([r["seconds"] for r in history[-window:]]))
        left = (epochs - len(history)) * per_epoch / 60.0
        spent = sum(r["seconds"] for r in history) / 60.0
        if budget_minutes > 0 and budget_minutes - spent < left:
            left = max(budget_minutes - spent, 0.0)
            return line + f" (~{left:.0f} min left of its {budget_minutes:g}-min budget)"
        line += f" (~{left / 60.0:.1f} h left)" if left >= 90 else f" (~{left:.0f} min left)"
    return line


def evaluated_checkpoint(run: Path, proto: Protocol, manifest: Manifest | None = None) -> Path:
    """The checkpoint of ``run`` that the protocol evaluates; for ``average`` it is made
    (``bilateral-average --run RUN --last N``) when the run does not have it yet."""
    if proto.checkpoint != "average":
        return run / f"{proto.checkpoint}.pt"
    from learning.average import run_average
    from learning.checkpoint import CheckpointError

    try:
        path, made = run_average(run, proto.average_last)
    except CheckpointError as exc:
        raise ExperimentError(f"--checkpoint average: {exc}") from None
    if made and manifest is not None:
        manifest.command(["bilateral-average", "--run", run, "--last", proto.average_last])
    return path


def short_of_tail_average(runs: list[Path], proto: Protocol) -> str | None:
    """With ``--checkpoint average``: the runs that kept fewer weights than ``--average-last``
    (a wall budget can end a run after a few kept epochs), all named at once with the largest
    ``--average-last`` every run allows; None when every run has enough."""
    if proto.checkpoint != "average" or not runs:
        return None
    from learning.average import kept_checkpoints

    kept = {run: len(kept_checkpoints(run)) for run in runs}
    short = [f"{run.name} kept {n}" for run, n in kept.items() if 0 < n < proto.average_last]
    if not short:
        return None
    allowed = min(kept.values())
    fix = (
        f"--average-last {allowed} is the most every run allows"
        if allowed
        else "a run without kept weights cannot be averaged"
    )
    return (
        f"--checkpoint average --average-last {proto.average_last}: "
        + ", ".join(short)
        + f" (epoch_NNNN.pt); {fix}"
    )
