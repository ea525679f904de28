"""``bilateral-train``: train a policy of any family (learning.families) on collected
demonstrations. The training loop is learning.trainer's (re-exported here)."""

from __future__ import annotations

from pathlib import Path

import torch

from learning.checkpoint import CheckpointError
from learning.config import ConfigError
from learning.dataset import build_training_set
from learning.devices import (  # noqa: F401  (re-exported: the public training API)
    Distributed,
    emulated_bf16_warning,
    pick_device,
    require_compiler,
    setup_distributed,
)
from learning.trainer import (  # noqa: F401  (re-exported: the public training API)
    EXCLUDED,
    LOSS_FEATURES,
    Trainer,
    clip_windows,
    dataset_fingerprint,
    future_targets,
    masked_mse,
    normalisation,
    plot_losses,
)


def main(argv: list[str] | None = None) -> int:
    import argparse
    import sys

    from bilateral.storage import EpisodeError
    from learning.config import ENCODERS
    from learning.dataset import DatasetError
    from learning.families import family_names, get_family, resolve_config

    parser = argparse.ArgumentParser(
        prog="bilateral-train",
        description="Train a policy (the each-layer-input LSTM, or another family) on "
        "collected demonstrations.",
    )
    parser.add_argument(
        "--family",
        choices=family_names(),
        default="lstm",
        help="policy family (learning/families.py): lstm = the paper's each-layer-input LSTM "
        "(default), chunked = a Bi-ACT-style chunked transformer",
    )
    parser.add_argument(
        "--data",
        type=Path,
        required=True,
        help="dataset directory from bilateral-collect (with episodes/)",
    )
    parser.add_argument(
        "--encoder",
        choices=ENCODERS,
        default="mlp",
        help="CNN+MLP or CNN+spatial softmax image encoder",
    )
    parser.add_argument(
        "--each-layer-input",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="lstm: image features into every LSTM layer and the output layer (default), or "
        "only the first layer; chunked: image tokens in every transformer layer (default), or "
        "the image fused into the state token only",
    )
    presets = "; ".join(f"{n}: {'/'.join(get_family(n).presets)}" for n in family_names())
    parser.add_argument(
        "--preset",
        default="cpu",
        help=f"the family's sizes (default cpu) - {presets}. lstm paper: 6x400, 5000 epochs; "
        "cpu: minutes on 2 cores (docs/policy_families.md for the chunked family's)",
    )
    parser.add_argument(
        "--config", type=Path, help="TOML overriding the preset ([model] and [train] tables)"
    )
    parser.add_argument("--out", type=Path, required=True, help="run directory")
    parser.add_argument("--epochs", type=int, help="total epochs (default: the preset's)")
    parser.add_argument(
        "--max-minutes",
        type=float,
        help="stop and save once the run has trained this long [min], counting the epochs "
        "before a --resume",
    )
    parser.add_argument("--seed", type=int, help="training seed (default: the preset's)")
    parser.add_argument("--resume", action="store_true", help="continue RUN/last.pt exactly")
    parser.add_argument(
        "--force",
        action="store_true",
        help="start over in an --out that already holds a run (its checkpoints are replaced)",
    )
    parser.add_argument("--device", help="torch device (default: cuda when present, else cpu)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument(
        "--strict",
        action="store_true",
        help="an unreadable episode is an error (default: it is skipped with a warning)",
    )
    args = parser.parse_args(argv)
    if args.seed is not None and args.seed < 0:
        parser.error(f"--seed {args.seed}: expected >= 0")

    def fail(message: str) -> int:
        print(f"bilateral-train: error: {message}", file=sys.stderr)
        return 2

    family = get_family(args.family)
    if args.preset not in family.presets:
        parser.error(
            f"--preset: {args.preset!r} is not a preset of the {args.family} family; expected "
            f"one of {list(family.presets)}"
        )
    try:
        config = resolve_config(
            args.family,
            args.preset,
            args.encoder,
            args.each_layer_input,
            args.config,
            epochs=args.epochs,
            seed=args.seed,
            max_minutes=args.max_minutes,
        )
    except ConfigError as exc:
        return fail(str(exc))
    if args.epochs is not None and args.epochs < 1:
        return fail("--epochs must be >= 1")
    if args.resume and not (args.out / "last.pt").exists():
        return fail(f"--resume: {args.out / 'last.pt'} does not exist")
    if args.resume and args.force:
        return fail("--resume and --force exclude each other")
    if not args.resume and not args.force and (args.out / "last.pt").exists():
        return fail(
            f"{args.out} already holds a run (last.pt); pass --resume to continue it, "
            "--force to start over, or choose another --out"
        )
    device = pick_device(args.device)
    dist = setup_distributed(device)
    import warnings

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # listed below, once
            data = build_training_set(args.data, strict=args.strict)
    except (DatasetError, EpisodeError) as exc:
        return fail(str(exc))
    if data.skipped and dist.main:
        print(f"warning: {len(data.skipped)} episode(s) skipped (--strict to stop instead):")
        for _, reason in data.skipped:
            print(f"  {reason}")
    if data.n_cut and dist.main:
        print(
            f"{data.n_cut} of {len(data.lengths)} sequences were longer than the padded "
            f"length {data.seq_len} and were cut"
        )
    bf16_note = emulated_bf16_warning(config, device)
    if bf16_note and dist.main:
        print(bf16_note)
    args.out.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(config.train.seed)
    if device.type == "cpu":
        torch.use_deterministic_algorithms(True, warn_only=True)
    try:
        trainer = family.trainer(config, data, args.out, device, dist, resume=args.resume)
    except (CheckpointError, ConfigError) as exc:
        return fail(str(exc))
    from bilateral.signals import graceful_stop

    with graceful_stop() as stop:
        history = trainer.run(progress=not args.no_progress, stop=stop)
    if dist.main and history:
        last = history[-1]
        print(
            f"{len(history)} epochs; last train loss {last['train_loss']:.5g}, val loss "
            f"{last['val_loss']:.5g}; best val {trainer.best_val:.5g}"
        )
        print(
            f"wrote {args.out / 'best.pt'}, {args.out / 'last.pt'}, {args.out / 'log.csv'}, "
            f"{args.out / 'loss.png'}"
        )
    if dist.world > 1:
        import torch.distributed as tdist

        tdist.destroy_process_group()
    return 130 if stop() else 0


if __name__ == "__main__":
    import sys

    sys.exit(main())
