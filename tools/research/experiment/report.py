"""``OUT/report.md``: the table beside the paper's, the sections of each stage, the loss
figure, and the evaluated checkpoints copied to ``OUT/models/``."""

from __future__ import annotations

import json
import time
from pathlib import Path

from tools.research.experiment.protocol import Protocol
from tools.research.experiment.provenance import Manifest, git_commit, log
from tools.research.experiment.report_sections import (
    diagnostics_section,
    ensemble_section,
    questions_section,
    selection_section,
    table1_section,
)
from tools.research.experiment.runs import evaluated_checkpoint, run_history
from tools.research.experiment.studies import MAX_COMMITTED_MB


def write_report(out: Path, proto: Protocol, runs: list[Path], manifest: Manifest):
    t0 = time.perf_counter()
    report = json.loads((out / "success.json").read_text())
    by_run = {Path(path).parent.name: model for path, model in report["models"].items()}
    runs = [run for run in runs if run.name in by_run]
    _loss_figure(out / "loss.png", runs)
    summary = json.loads((proto.data_dir(out) / "summary.json").read_text())
    title = (
        "Table I reproduced in simulation"
        if proto.study == "table1"
        else ("The paper's open questions, answered with the Table I protocol")
    )
    lines = [
        f"# {title}",
        "",
        f"Generated {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())} by "
        f"`tools/research/reproduce_table1.py --study {proto.study}` (commit "
        f"`{git_commit()}`); every command, setting and stage time is in `manifest.json`.",
        "",
        f"Protocol: {summary['total']['episodes']} teleoperated demonstrations at positions "
        f"{', '.join(f'{p:g}' for p in proto.positions)} "
        f"({proto.per_position - proto.val_per_position} training + "
        f"{proto.val_per_position} validation each; {summary['total']['lifted']} "
        "lifted"
        + (
            f"; the operator passes the end of {', '.join(proto.flow_through)} without stopping"
            if proto.flow_through
            else ""
        )
        + (
            f"; {summary.get('operator', {}).get('detoured', 0)} of them approach past a decoy "
            f"beside the object first (detour probability {proto.detour_probability:g})"
            if proto.detour_probability
            else ""
        )
        + f"); preset `{proto.preset}`; training seeds {list(proto.seeds)}; the "
        + (
            f"average of the weights of each run's newest {proto.average_last} kept "
            "checkpoints (`bilateral-average`; the rule fixed before evaluating); "
            if proto.checkpoint == "average"
            else f"`{proto.checkpoint}` checkpoint of each run (fixed before evaluating); "
        )
        + f"{len(report['positions'])} positions x {proto.eval_trials} trials with the same "
        f"seeded perturbations for every model (evaluation seed {proto.eval_seed}). Success = "
        "the object lifted (paper, Task design).",
        "",
    ]
    if proto.study == "table1":
        lines += table1_section(proto, report["positions"], by_run)
    else:
        lines += questions_section(out, proto, report["positions"], by_run)
    lines += selection_section(out, proto, report["positions"], by_run)
    lines += ensemble_section(out, proto, report["positions"], by_run)
    lines += ["![success per position](success.png)", ""]
    lines += diagnostics_section(out, proto, runs, by_run)
    (out / "report.md").write_text("\n".join(lines) + "\n")
    _copy_models(out, proto, runs)
    manifest.stage("report", time.perf_counter() - t0)


def _loss_figure(path: Path, runs: list[Path]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    for run in runs:
        history = run_history(run)
        if not history:
            continue
        ax = axes[0 if run.name.startswith("mlp") else 1]
        style = "-" if "-w-" in run.name else "--"
        ax.semilogy([r["val_loss"] for r in history], style, label=run.name)
    for ax, title in zip(axes, ("CNN + MLP", "CNN + spatial softmax"), strict=True):
        ax.set_title(f"{title}: validation MSE")
        ax.set_xlabel("epoch")
        ax.grid(True, alpha=0.3)
        if ax.lines:
            ax.legend(fontsize=7)
    axes[0].set_ylabel("MSE (denormalised, joint 2 excluded)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _copy_models(out: Path, proto: Protocol, runs: list[Path]) -> None:
    """Weights-only copies of the evaluated checkpoints, when small enough to commit."""
    import torch

    from learning.checkpoint import load_checkpoint

    models = out / "models"
    models.mkdir(exist_ok=True)
    for run in runs:
        dst = models / f"{run.name}.pt"
        if dst.exists():
            continue
        state = load_checkpoint(evaluated_checkpoint(run, proto))
        state["optimizer"] = None
        tmp = dst.with_suffix(".tmp")
        torch.save(state, tmp)
        if tmp.stat().st_size > MAX_COMMITTED_MB * 1e6:
            tmp.unlink()
            log(f"report: {run.name} checkpoint is over {MAX_COMMITTED_MB:g} MB; not copied")
        else:
            tmp.replace(dst)
    _copy_ensembles(out, models)


def _copy_ensembles(out: Path, models: Path) -> None:
    """Each evaluated ensemble file again under ``models/``, naming the copied checkpoints,
    so ``bilateral-eval --policy models/<ensemble>.toml`` re-runs it from the committed files."""
    from learning.ensemble import ensemble_members, ensemble_text

    for file in sorted((out / "ensembles").glob("*.toml")):
        copies = [models / f"{m.parent.name}.pt" for m in ensemble_members(file)]
        if not all(c.exists() for c in copies):
            log(f"report: {file.name}: a member checkpoint is not under models/; not copied")
            continue
        dst = models / file.name
        dst.write_text(
            ensemble_text(dst, copies, f"{file.name} of ensembles/, members from models/")
        )
