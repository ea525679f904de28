"""The end-to-end pipeline behind ``make demo``: collect, train the paper's each-layer LSTM
and the chunked transformer on the same demonstrations, evaluate both into one table,
attribute (LSTM), record videos, report. Training is bit-reproducible for a seed and thread
count (learning.models.gather_rows), so two demos on one machine give the same table."""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np


@dataclass
class PipelineConfig:
    positions: tuple[float, ...] = (0.0, 1.0, 2.0, 3.0, 4.0)
    per_position: int = 3
    val_per_position: int = 1
    #: Kept at ``cpu`` (4 x 96) with the best-validation checkpoint: one demo run with the
    #: ``table1`` preset and ``last`` gave 31.8 % over 22 rollouts, against 36.4 % and 59.1 %
    #: for this configuration (results/README.md: the demo's history).
    preset: str = "cpu"
    encoder: str = "mlp"
    each_layer_input: bool = True
    #: Training length in epochs, the same on every CPU: a wall budget makes the model depend on
    #: the machine (8 minutes gave 156 epochs on an Intel Xeon, 87 on an AMD EPYC without
    #: AVX-512; results/README.md: the demo's history). 150 is about the Xeon run's count.
    train_epochs: int = 150
    #: Optional wall cap on training [min]; None: the epochs alone decide.
    train_minutes: float | None = None
    eval_positions: tuple[float, ...] | None = None  # None: the paper's 11
    eval_trials: int = 2
    workers: int = 2
    video_position: float = 2.0
    seed: int = 0
    #: Evaluated checkpoint, "best" or "last". Table I evaluates "last": there the best-validation
    #: criterion favours the model class that ignores the image (results/README.md: table1). The
    #: tail average (results/README.md: tail_average) needs 300 epochs of kept weights; the demo
    #: trains 150.
    checkpoint: str = "best"
    #: Segments the simulated operator passes without stopping (bilateral-collect --flow-through).
    #: "approach": no rest above the object before the descent, which took the every-layer CNN+MLP
    #: from 63.6 / 45.5 % to 90.9 / 81.8 % at Table I's scale under a checkpoint rule fixed
    #: beforehand (results/README.md: tail_average); () = the default operator.
    flow_through: tuple[str, ...] = ("approach",)
    #: Also train the chunked transformer (family ``chunked``, learning/chunked.py) on the same
    #: demonstrations and evaluate it beside the LSTM (one table).
    chunked: bool = True
    #: Its preset: ``cpu`` = 10 epochs x 20,000 samples, about 2 min on 2 cores.
    chunked_preset: str = "cpu"
    #: Its epochs (None: the preset's); its final weights are evaluated (results/README.md:
    #: chunked).
    chunked_epochs: int | None = None


def run_pipeline(out: Path, cfg: PipelineConfig, log=print) -> Path:
    """Run every stage into ``out`` and write ``out/report.md``; returns the report path."""
    import torch

    from bilateral.collect import collect
    from bilateral.video import EpisodeVideo
    from learning.attribution import attribution_matrix, plot_matrix
    from learning.autonomous import run_policy
    from learning.config import preset
    from learning.dataset import build_training_set
    from learning.evaluate import evaluate
    from learning.families import get_family
    from learning.runner import PolicyRunner, load_policy
    from learning.train import Trainer
    from sim import GRID_POSITIONS

    out.mkdir(parents=True, exist_ok=True)
    times = {}

    stages = 6 if cfg.chunked else 5
    t0 = time.perf_counter()
    log(f"[1/{stages}] collecting {len(cfg.positions) * cfg.per_position} demonstrations ...")
    summary = collect(
        out / "data",
        list(cfg.positions),
        cfg.per_position,
        cfg.val_per_position,
        cfg.seed,
        flow_through=tuple(cfg.flow_through),
    )
    times["collect"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    cap = f" (at most {cfg.train_minutes:g} min)" if cfg.train_minutes else ""
    log(
        f"[2/{stages}] training the LSTM ({cfg.preset} preset) for {cfg.train_epochs} "
        f"epochs{cap} ..."
    )
    data = build_training_set(out / "data")
    config = preset(cfg.preset, cfg.encoder, cfg.each_layer_input)
    run = out / "run"
    run.mkdir(exist_ok=True)
    torch.manual_seed(config.train.seed)
    trainer = Trainer(config, data, run, torch.device("cpu"))
    history = trainer.run(epochs=cfg.train_epochs, max_minutes=cfg.train_minutes or None)
    times["train"] = time.perf_counter() - t0
    policies = [run / f"{cfg.checkpoint}.pt"]

    chunked_history = None
    if cfg.chunked:
        t0 = time.perf_counter()
        family = get_family("chunked")
        chunked_config = family.preset(cfg.chunked_preset, cfg.encoder, cfg.each_layer_input)
        epochs = cfg.chunked_epochs or chunked_config.train.epochs
        log(f"[3/{stages}] training the chunked transformer ({cfg.chunked_preset} preset) "
            f"for {epochs} epochs{cap} ...")  # fmt: skip
        chunked_run = out / "run_chunked"
        chunked_run.mkdir(exist_ok=True)
        chunked_trainer = family.trainer(chunked_config, data, chunked_run, torch.device("cpu"))
        chunked_history = chunked_trainer.run(
            epochs=epochs, max_minutes=cfg.train_minutes or None, progress=True
        )
        times["train_chunked"] = time.perf_counter() - t0
        policies.append(chunked_run / "last.pt")

    t0 = time.perf_counter()
    positions = list(cfg.eval_positions or GRID_POSITIONS)
    log(f"[{stages - 2}/{stages}] evaluating {len(policies)} policies at {len(positions)} "
        f"positions x {cfg.eval_trials} trials ...")  # fmt: skip
    report = evaluate(policies, positions, cfg.eval_trials, out / "eval", cfg.workers, cfg.seed)
    times["evaluate"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    log(f"[{stages - 1}/{stages}] attribution matrix (LSTM) ...")
    runner = PolicyRunner.load(run / f"{cfg.checkpoint}.pt")
    policy = runner.policy
    rollouts = sorted((out / "eval" / "rollouts" / "model0").glob("*.npz"))
    matrix = attribution_matrix(policy, rollouts)
    np.save(out / "attribution.npy", matrix)
    plot_matrix(
        matrix,
        policy.cfg.lstm_layers,
        out / "attribution.png",
        f"attribution matrix ({cfg.encoder}, each-layer input "
        f"{'on' if cfg.each_layer_input else 'off'}, {len(rollouts)} rollouts)",
    )
    times["attribution"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    log(f"[{stages}/{stages}] videos of autonomous runs at position {cfg.video_position:g} ...")
    lifted = {}
    for name, path in zip(("autonomous.mp4", "autonomous_chunked.mp4"), policies, strict=False):
        video = EpisodeVideo(out / name, overwrite=True)
        video_policy, video_state = load_policy(path)
        result = run_policy(video_policy, video_state, cfg.video_position, cfg.seed, video=video)
        video.finish()
        lifted[name] = result.lifted
    times["video"] = time.perf_counter() - t0

    models = list(report["models"].values())
    totals = "; ".join(
        f"{m['label']['encoder']} {m['label']['each_layer_input']}: {100 * m['total']:.1f} %"
        for m in models
    )
    chunked_lines = []
    if chunked_history:
        chunked_lines = [
            "",
            f"Chunked transformer (`{cfg.chunked_preset}` preset, learning/chunked.py): "
            f"{len(chunked_history)} epoch{'s' if len(chunked_history) != 1 else ''} x "
            f"{chunked_config.train.samples_per_epoch} samples "
            f"in {times['train_chunked'] / 60:.1f} min; validation chunk loss (L1, normalised) "
            f"{chunked_history[0]['val_loss']:.4g} -> {chunked_history[-1]['val_loss']:.4g}; "
            "its final weights are evaluated.",
            "",
            "![chunked loss curve](run_chunked/loss.png)",
        ]
    lines = [
        "# make demo: bilateral imitation learning, end to end",
        "",
        f"Generated {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}.",
        "",
        "## 1. Demonstrations",
        "",
        f"{summary['total']['episodes']} teleoperated demonstrations (4-channel bilateral "
        f"control, simulated operator) at positions {', '.join(f'{p:g}' for p in cfg.positions)}"
        f": {summary['total']['lifted']} lifted, {summary['total']['placed']} placed. "
        + (
            f"The operator passes the end of {', '.join(cfg.flow_through)} without stopping. "
            if cfg.flow_through
            else ""
        )
        + "Files: `data/episodes/`, `data/summary.json`.",
        "",
        "## 2. Training",
        "",
        f"Preset `{cfg.preset}`, encoder `{cfg.encoder}`, each-layer input "
        f"{'on' if cfg.each_layer_input else 'off'}: {len(history)} epochs in "
        f"{times['train'] / 60:.1f} min; validation loss {history[0]['val_loss']:.4g} -> "
        f"{history[-1]['val_loss']:.4g} (best {trainer.best_val:.4g}). "
        f"{len(data.subset('train'))} training / {len(data.subset('val'))} validation "
        f"sequences of {data.seq_len} steps at 50 Hz.",
        "",
        "![loss curve](run/loss.png)",
        *chunked_lines,
        "",
        "## 3. Autonomous success rate",
        "",
        (out / "eval" / "success.md").read_text(),
        "![success per position](eval/success.png)",
        "",
        f"Lifted, over {len(models[0]['rollouts'])} rollouts each: {totals}.",
        "",
        "## 4. Attribution matrix (LSTM)",
        "",
        "![attribution](attribution.png)",
        "",
        f"Largest image-feature attribution per output, averaged over outputs: "
        f"{matrix[:, 24:56].max(axis=1).mean():.3f} (1 = as large as the row's largest input).",
        "",
        "## 5. Video",
        "",
        *[
            f"`{name}`: the {'LSTM' if name == 'autonomous.mp4' else 'chunked'} policy at "
            f"position {cfg.video_position:g} (lifted: {was_lifted})."
            for name, was_lifted in lifted.items()
        ],
        "",
        "## Time per stage",
        "",
        "| stage | minutes |",
        "|---|---|",
        *[f"| {k} | {v / 60:.1f} |" for k, v in times.items()],
        "",
        f"This is the `{cfg.preset}` preset trained {len(history)} epochs (checkpoint "
        f"`{cfg.checkpoint}`);"
        " the paper's models train 5000 epochs "
        "(README: the paper-scale experiment).",
    ]
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n")
    (out / "timings.json").write_text(json.dumps(times, indent=1) + "\n")
    return path
