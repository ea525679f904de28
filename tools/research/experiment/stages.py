"""The stages other than training: collect, select, eval, ensemble and attribution."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from tools.research.experiment import ExperimentError
from tools.research.experiment.protocol import Protocol
from tools.research.experiment.provenance import Manifest, log
from tools.research.experiment.runs import evaluated_checkpoint, short_of_tail_average
from tools.research.experiment.studies import Variant


def stage_collect(out: Path, proto: Protocol, manifest: Manifest, progress: bool) -> dict:
    from bilateral.collect import collect
    from bilateral.task import Detour

    data = proto.data_dir(out)
    expected = len(proto.positions) * proto.per_position
    summary_path = data / "summary.json"
    if summary_path.exists():
        summary = json.loads(summary_path.read_text())
        flows = summary.get("operator", {}).get("flow_through", [""])
        if flows != [" ".join(proto.flow_through)]:
            raise ExperimentError(
                f"{data}: its demonstrations were collected with "
                f"flow_through {flows} ('' = none), the protocol's is "
                f"{' '.join(proto.flow_through)!r}; use --flow-through to match or another --out"
            )
        detours = summary.get("operator", {}).get("detour_probability", [0.0])
        if detours != [proto.detour_probability]:
            raise ExperimentError(
                f"{data}: its demonstrations were collected with "
                f"detour probability {detours}, the protocol's is {proto.detour_probability}; "
                "use --detour-probability to match or another --out"
            )
        if summary.get("total", {}).get("episodes") == expected:
            log(f"collect: {data} already holds {expected} demonstrations")
            return summary
        if summary.get("total", {}).get("episodes", 0) > 0 or proto.data:
            raise ExperimentError(
                f"{data} holds {summary['total']['episodes']} "
                f"demonstrations, the protocol {expected}; use another --out"
            )
    if proto.data:
        raise ExperimentError(f"--data {data}: no summary.json there")
    log(f"collect: {expected} demonstrations at positions {list(proto.positions)}")
    t0 = time.perf_counter()
    summary = collect(
        data,
        list(proto.positions),
        proto.per_position,
        proto.val_per_position,
        proto.collect_seed,
        progress=progress,
        flow_through=proto.flow_through,
        detour=Detour(probability=proto.detour_probability),
    )
    manifest.stage("collect", time.perf_counter() - t0, total=summary["total"])
    return summary


def stage_eval(out: Path, proto: Protocol, runs: list[Path], manifest: Manifest, progress: bool):
    from learning.evaluate import evaluate
    from sim import GRID_POSITIONS

    short = short_of_tail_average(runs, proto)
    if short:
        raise ExperimentError(f"{short}")
    policies = [evaluated_checkpoint(run, proto, manifest) for run in runs]
    positions = list(proto.eval_positions or GRID_POSITIONS)
    log(
        f"eval: {len(policies)} models x {len(positions)} positions x {proto.eval_trials} "
        f"trials on {proto.workers} processes"
    )
    t0 = time.perf_counter()
    manifest.command(
        [
            "bilateral-eval",
            "--policy",
            *policies,
            "--trials",
            proto.eval_trials,
            "--seed",
            proto.eval_seed,
            "--workers",
            proto.workers,
            "--out",
            out,
            "--resume",
        ]
    )
    report = evaluate(
        policies,
        positions,
        proto.eval_trials,
        out,
        proto.workers,
        proto.eval_seed,
        progress=progress,
        resume=True,
        rollout_names=[run.name for run in runs],
    )
    manifest.stage("eval", time.perf_counter() - t0)
    return report


def stage_select(out: Path, proto: Protocol, runs: list[Path], manifest: Manifest, progress: bool):
    """Closed-loop validation of each model's seeds at the training positions
    (``bilateral-select``): ``OUT/selection/<model>/selection.json`` where a model has two or
    more finished seeds. Never the evaluation's seed (refused on the command line)."""
    from learning.evaluate import evaluate
    from learning.selection import rank_candidates, write_selection

    t0 = time.perf_counter()
    for variant, by_seed in models_with_seeds(proto, runs, "select", "choose"):
        mine = list(by_seed.values())
        seed_of = {run.name: seed for seed, run in by_seed.items()}
        policies = [evaluated_checkpoint(run, proto, manifest) for run in mine]
        where = out / "selection" / variant.name
        log(
            f"select: {variant.name}: {len(mine)} seeds x {len(proto.positions)} training "
            f"positions x {proto.validation_trials} trials, seed {proto.validation_seed}"
        )
        manifest.command(
            ["bilateral-select", "--policy", *policies, "--positions", *proto.positions,
             "--trials", proto.validation_trials, "--seed", proto.validation_seed,
             "--workers", proto.workers, "--out", where, "--resume"]
        )  # fmt: skip
        report = evaluate(
            policies,
            list(proto.positions),
            proto.validation_trials,
            where,
            proto.workers,
            proto.validation_seed,
            progress=progress,
            resume=True,
            rollout_names=[run.name for run in mine],
        )
        seeds = {str(p): seed_of[run.name] for p, run in zip(policies, mine, strict=True)}
        rows = rank_candidates(report, seeds)
        for row in rows:
            row["run"] = Path(row["path"]).parent.name
        write_selection(
            where,
            rows,
            list(proto.positions),
            proto.validation_trials,
            proto.validation_seed,
            selected_run=rows[0]["run"],
        )
        log(f"select: {variant.name}: {rows[0]['run']} ({rows[0]['lifted']}/{rows[0]['rollouts']})")
    manifest.stage("select", time.perf_counter() - t0)


def ensemble_file(out: Path, proto: Protocol, variant: Variant, seeds: list[int]) -> Path:
    """Where the ensemble of ``variant``'s ``seeds`` is written (one file per member list, so
    a later invocation with more finished seeds writes a new one beside it)."""
    return out / "ensembles" / f"{variant.name}-x{len(seeds)}-s{'-'.join(map(str, seeds))}.toml"


def models_with_seeds(proto: Protocol, runs: list[Path], stage: str, what: str) -> list:
    """Per model with two or more finished seeds, ``(variant, {seed: run})`` in seed order;
    a model with fewer is logged as ``stage: <model> has N finished seed(s); nothing to
    <what>`` and left out (the select and ensemble stages work across a model's seeds)."""
    found, finished = [], {run.name: run for run in runs}
    for variant in proto.variants():
        mine = {
            seed: finished[proto.run_name(variant, seed)]
            for seed in proto.seeds
            if proto.run_name(variant, seed) in finished
        }
        if len(mine) < 2:
            log(f"{stage}: {variant.name} has {len(mine)} finished seed(s); nothing to {what}")
            continue
        found.append((variant, mine))
    return found


def stage_ensemble(out: Path, proto: Protocol, runs: list[Path], manifest: Manifest, progress):
    """Per model, the ensemble of all its finished seeds (``OUT/ensembles/<model>-x<K>-s...
    .toml``: the evaluated checkpoint of each seed, the uniform mean of their commands) at the
    table's positions, trials and evaluation seed, so each trial is paired with the members'
    own rows; ``OUT/ensembles/success.*``. The members are every finished seed: none is chosen."""
    from learning.ensemble import ensemble_text
    from learning.evaluate import evaluate
    from sim import GRID_POSITIONS

    t0 = time.perf_counter()
    files, names = [], []
    for variant, by_seed in models_with_seeds(proto, runs, "ensemble", "average"):
        seeds, mine = list(by_seed), list(by_seed.values())
        path = ensemble_file(out, proto, variant, seeds)
        path.parent.mkdir(exist_ok=True)
        members = [evaluated_checkpoint(run, proto, manifest) for run in mine]
        rule = (
            f"the average of the newest {proto.average_last} kept checkpoints"
            if proto.checkpoint == "average"
            else f"{proto.checkpoint}.pt"
        )
        text = ensemble_text(
            path,
            members,
            f"tools/research/reproduce_table1.py stage ensemble: {variant.name}, training seeds "
            f"{', '.join(map(str, seeds))}\n(every finished seed; each member is {rule})",
        )
        if not path.exists() or path.read_text() != text:
            path.write_text(text)  # rollouts of a changed file are redone (resume digest)
        files.append(path)
        names.append(path.stem)
    if not files:
        manifest.stage("ensemble", time.perf_counter() - t0)
        return None
    positions = list(proto.eval_positions or GRID_POSITIONS)
    where = out / "ensembles"
    log(
        f"ensemble: {len(files)} ensembles x {len(positions)} positions x {proto.eval_trials} "
        f"trials on {proto.workers} processes"
    )
    manifest.command(
        ["bilateral-eval", "--policy", *files, "--trials", proto.eval_trials,
         "--seed", proto.eval_seed, "--workers", proto.workers, "--out", where, "--resume"]
    )  # fmt: skip
    report = evaluate(
        files,
        positions,
        proto.eval_trials,
        where,
        proto.workers,
        proto.eval_seed,
        progress=progress,
        resume=True,
        rollout_names=names,
    )
    manifest.stage("ensemble", time.perf_counter() - t0)
    return report


def stage_attribution(out: Path, proto: Protocol, runs: list[Path], manifest: Manifest) -> None:
    from learning.attribution import attribution_matrix, plot_matrix
    from learning.runner import policy_from_checkpoint

    t0 = time.perf_counter()
    adir = out / "attribution"
    adir.mkdir(exist_ok=True)
    for run in runs:
        npy = adir / f"{run.name}.npy"
        if not npy.exists():
            policy, _ = policy_from_checkpoint(evaluated_checkpoint(run, proto))
            rollouts = sorted((out / "rollouts" / run.name).glob("*.npz"))
            log(f"attribution: {run.name} over {len(rollouts)} rollouts")
            matrix = attribution_matrix(policy, rollouts, progress=False)
            np.save(npy, matrix)
            mask = "".join("1" if k else "0" for k in policy.cfg.mask())
            plot_matrix(
                matrix,
                policy.cfg.lstm_layers,
                adir / f"{run.name}.png",
                f"{run.name}: {policy.cfg.encoder}, image input mask {mask} "
                f"({len(rollouts)} rollouts)",
            )
    manifest.stage("attribution", time.perf_counter() - t0)
