"""Benchmark the trainer: seconds per epoch, today's code against a baseline commit, same data.

    python tools/bench/bench_train.py --data DATASET [--baseline COMMIT] [--steps N]
        [--json FILE] [--force]
    python tools/bench/bench_train.py --data DATASET --preset paper --device cuda \\
        --epochs-total 5000

The baseline trainer is the ``learning`` package of ``--baseline`` (default: the commit before
the Table I work), extracted with ``git show`` into a temporary package and run on the same
dataset, model configuration, batch composition and threads. Cases, per encoder:

- ``baseline, cpu batching``: the baseline code with the ``cpu`` preset's batching of that
  commit (8 sequences, 4 phase offsets of a demonstration per batch) on the ``table1`` model;
- ``baseline``: the baseline code with the ``table1`` batching (20 = 2 demonstrations x all
  10 phase offsets: every frame encoded once per epoch);
- ``now, float32``: today's code, same settings, the whole batch's frames encoded at once
  (the spatial softmax's temperature folded into the last convolution);
- ``now, bf16``: the same with ``encoder_bf16`` (bfloat16 convolutions);
- ``now, bf16, chunks of N``: the frames encoded in chunks of ``--chunk-frames``, each chunk
  recomputed in the backward pass (``encoder_chunk_frames``);
- ``now, bf16, chunks, compiled``: the same through ``torch.compile`` (``encoder_compile``);
- ``now (the preset)``: the preset's own settings.

With ``--float32-grid`` today's cases are instead the encoder in float32 at chunks of 16, 32
and 64 frames compiled, 32 not compiled and the whole batch (for a CPU without native
bfloat16, where the preset's ``encoder_bf16`` is emulated; BENCHMARKS.md), and chunks of 32
compiled with bfloat16's rounding in float32 (``encoder_bf16_emulated``). ``--config``
applies a TOML over the preset for today's cases (e.g. a recipe such as
``results/table1_select/configs/recon_fp32.toml``).

Each case times ``--steps`` optimiser steps after one warm-up step (which also compiles) and
reports seconds per
epoch (steps x steps per epoch) and the speed-up over the first case. With ``--epochs-total``
it also extrapolates the time of a whole training (the paper: 5000 epochs took 10 h for
CNN+MLP and 24 h for CNN+spatial softmax on an RTX A6000).
"""

from __future__ import annotations

import argparse
import importlib
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from tools.bench.bench_output import add_output_flags, check_output, write_result  # noqa: E402

DEFAULT_BASELINE = "60b3791"


def load_baseline(commit: str, into: Path):
    """The ``learning`` package of ``commit`` as the importable package ``learning_baseline``."""
    names = subprocess.run(
        ["git", "ls-tree", "--name-only", commit, "learning/"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    ).stdout.split()
    pkg = into / "learning_baseline"
    pkg.mkdir(parents=True)
    for name in names:
        show = ["git", "show", f"{commit}:{name}"]
        text = subprocess.run(show, cwd=ROOT, capture_output=True, text=True, check=True).stdout
        text = text.replace("from learning.", "from learning_baseline.").replace(
            "import learning.", "import learning_baseline."
        )
        (pkg / Path(name).name).write_text(text)
    sys.path.insert(0, str(into))
    return (
        importlib.import_module("learning_baseline.config"),
        importlib.import_module("learning_baseline.train"),
    )


def time_case(config_mod, train_mod, data, model_cfg, train_cfg, device, steps: int) -> dict:
    config = config_mod.Config(model_cfg, train_cfg)
    out = Path(tempfile.mkdtemp())
    try:
        trainer = train_mod.Trainer(config, data, out, device)
        order = trainer.epoch_order(0)
        n = trainer.steps_per_epoch()
        trainer.train_step(0, 0, order)  # warm-up
        if device.type == "cuda":
            torch.cuda.synchronize()
        t0 = time.perf_counter()
        for s in range(1, 1 + steps):
            trainer.train_step(0, s % n, order)
        if device.type == "cuda":
            torch.cuda.synchronize()
        per_step = (time.perf_counter() - t0) / steps
    finally:
        shutil.rmtree(out, ignore_errors=True)
    return {"s_per_step": per_step, "steps_per_epoch": n, "s_per_epoch": per_step * n}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", type=Path, required=True, help="dataset directory")
    parser.add_argument("--baseline", default=DEFAULT_BASELINE, help="baseline git commit")
    parser.add_argument("--preset", default="table1", help="model preset (default table1)")
    parser.add_argument("--steps", type=int, default=4, help="timed steps per case")
    parser.add_argument("--threads", type=int, default=2, help="torch threads")
    parser.add_argument("--device", default="cpu", help="torch device")
    parser.add_argument("--encoders", nargs="+", default=["mlp", "spatial-softmax"])
    parser.add_argument("--epochs-total", type=int, help="extrapolate a training of N epochs")
    parser.add_argument(
        "--chunk-frames",
        type=int,
        default=32,
        help="encoder chunk size of the chunked cases (default 32)",
    )
    parser.add_argument("--no-baseline", action="store_true", help="time today's code only")
    parser.add_argument(
        "--config", type=Path, help="TOML applied over the preset for today's cases"
    )
    parser.add_argument(
        "--float32-grid",
        action="store_true",
        help="today's cases: float32 encoder at chunks of 16/32/64 compiled, 32 not compiled, "
        "whole batch (instead of the bf16 cases)",
    )
    add_output_flags(parser, required=False)
    args = parser.parse_args(argv)
    check_output(parser, args.json, args.force)
    torch.set_num_threads(args.threads)
    device = torch.device(args.device)

    from learning import config as now_config
    from learning import train as now_train
    from learning.dataset import build_training_set

    data = build_training_set(args.data)
    results = {
        "data": str(args.data),
        "sequences": int(len(data.subset("train"))),
        "seq_len": data.seq_len,
        "threads": args.threads,
        "device": str(device),
        "baseline": args.baseline,
        "cases": [],
    }
    tmp = Path(tempfile.mkdtemp())
    try:
        base = None if args.no_baseline else load_baseline(args.baseline, tmp)
        for encoder in args.encoders:
            now = now_config.preset(args.preset, encoder, True)
            if args.config:
                now = now.overridden(args.config)
            cases = []
            if base is not None:
                old_cfg, old_train = base
                old_model = old_cfg.ModelConfig(
                    **{
                        k: v
                        for k, v in now.model.__dict__.items()
                        if k in old_cfg.ModelConfig.__dataclass_fields__
                    }
                )
                old_fields = old_cfg.TrainConfig.__dataclass_fields__
                same = {k: v for k, v in now.train.__dict__.items() if k in old_fields}
                cpu_batching = dict(same, batch_size=8, offsets_per_batch=4)
                cases += [
                    ("baseline, cpu batching", old_cfg, old_train, old_model,
                     old_cfg.TrainConfig(**cpu_batching)),
                    ("baseline", old_cfg, old_train, old_model, old_cfg.TrainConfig(**same)),
                ]  # fmt: skip
            whole = dict(encoder_chunk_frames=0, encoder_compile=False)
            chunked = dict(encoder_chunk_frames=args.chunk_frames, encoder_compile=False)
            compiled = dict(encoder_chunk_frames=args.chunk_frames, encoder_compile=True)
            now_cases = (
                ("now, float32", dict(whole, encoder_bf16=False)),
                ("now, bf16", dict(whole, encoder_bf16=True)),
                (f"now, bf16, chunks of {args.chunk_frames}", dict(chunked, encoder_bf16=True)),
                ("now, bf16, chunks, compiled", dict(compiled, encoder_bf16=True)),
                ("now (the preset)", {}),
            )
            if args.float32_grid:
                fp32 = dict(encoder_bf16=False)
                now_cases = tuple(
                    (f"fp32, chunks of {n}, compiled", dict(fp32, encoder_chunk_frames=n,
                                                            encoder_compile=True))
                    for n in (32, 16, 64)
                ) + (
                    ("fp32, chunks of 32", dict(fp32, encoder_chunk_frames=32,
                                                encoder_compile=False)),
                    ("fp32, whole batch", dict(fp32, encoder_chunk_frames=0,
                                               encoder_compile=False)),
                    ("fp32, bf16 rounding, chunks of 32, compiled",
                     dict(fp32, encoder_bf16_emulated=True, encoder_chunk_frames=32,
                          encoder_compile=True)),
                )  # fmt: skip
            cases += [
                (label, now_config, now_train, now.model, replace(now.train, **fields))
                for label, fields in now_cases
            ]
            first = None
            for label, cmod, tmod, mcfg, tcfg in cases:
                timing = time_case(cmod, tmod, data, mcfg, tcfg, device, args.steps)
                first = first or timing["s_per_epoch"]
                row = {
                    "encoder": encoder,
                    "case": label,
                    **timing,
                    "speedup": first / timing["s_per_epoch"],
                }
                if args.epochs_total:
                    row["extrapolated_hours"] = timing["s_per_epoch"] * args.epochs_total / 3600
                results["cases"].append(row)
                extra = (
                    f", {row['extrapolated_hours']:.1f} h for {args.epochs_total} epochs"
                    if args.epochs_total
                    else ""
                )
                print(
                    f"{encoder:>16} | {label:<24} | {timing['s_per_epoch']:7.2f} s/epoch "
                    f"({timing['steps_per_epoch']} steps) | x{row['speedup']:.2f}{extra}",
                    flush=True,
                )
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    if args.json:
        write_result(args.json, results, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
