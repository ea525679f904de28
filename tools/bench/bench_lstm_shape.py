"""Benchmark the each-layer LSTM alone: does a batch's shape or the width buy CPU training time?

    python tools/bench/bench_lstm_shape.py --json FILE [--force] [--threads 1]
        [--shapes 20x461 40x461 ...] [--hidden 96 64 48] [--repeats 3]

The ``table1`` preset's CNN+MLP trainer spends most of a step in the six LSTM layers (461
sequential time steps per sequence; BENCHMARKS.md). This times one optimiser step (forward,
backward, Adam) of the preset's ``EachLayerLSTM`` (6 layers, image features at every layer
and the output layer) on random joints and features, no encoder, one torch thread by default
(the table's trainings run two one-thread processes side by side):

- at the preset's width for each ``--shapes`` entry BxT (B sequences of T steps): the
  trainer's batch (20 x 461), twice the batch, and windows of the sequences (random temporal
  clipping) with the batch grown so that B x T stays about the same;
- at the trainer's shape for each ``--hidden`` width.

Each case reports seconds per step and seconds per epoch-equivalent (an epoch of
``--epoch-sequence-steps`` sequence-steps, default 200 x 461, the Table I training split),
and its speed-up over the first shape at the preset's width, all in one run.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # run from a checkout
from learning.config import preset  # noqa: E402
from learning.models import IMAGE_FEATURES, JOINT_FEATURES, EachLayerLSTM  # noqa: E402
from tools.bench.bench_output import add_output_flags, check_output, print_result, write_result  # noqa: E402

DEFAULT_SHAPES = ("20x461", "40x461", "60x154", "100x93", "200x47")
DEFAULT_HIDDEN = (96, 64, 48)


def parse_shape(text: str) -> tuple[int, int]:
    """'BxT' -> (B, T), both >= 1 (argparse type)."""
    try:
        batch, steps = (int(part) for part in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"shape {text!r}: expected BATCHxSTEPS, e.g. 20x461"
        ) from None
    if batch < 1 or steps < 1:
        raise argparse.ArgumentTypeError(f"shape {text!r}: batch and steps must be >= 1")
    return batch, steps


def time_step(layers: int, hidden: int, mask, batch: int, steps: int, repeats: int) -> float:
    """Best of ``repeats`` seconds for one forward + backward + Adam step, after one warm-up."""
    torch.manual_seed(0)
    lstm = EachLayerLSTM(layers, hidden, mask)
    opt = torch.optim.Adam(lstm.parameters(), lr=1e-3)
    joints = torch.randn(batch, steps, JOINT_FEATURES)
    features = torch.randn(batch, steps, IMAGE_FEATURES, requires_grad=True)
    target = torch.randn(batch, steps, JOINT_FEATURES)

    def step() -> None:
        opt.zero_grad()
        out, _ = lstm(joints, features)
        torch.mean((out - target) ** 2).backward()
        opt.step()

    step()
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        step()
        best = min(best, time.perf_counter() - t0)
    return best


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="bench_lstm_shape",
        description="Time the table1 preset's each-layer LSTM (no encoder) per training step "
        "at several batch shapes and widths, in one run.",
    )
    add_output_flags(parser)
    parser.add_argument(
        "--shapes",
        nargs="+",
        type=parse_shape,
        default=[parse_shape(s) for s in DEFAULT_SHAPES],
        metavar="BxT",
        help="batch shapes at the preset's width; the first is the reference "
        f"(default: {' '.join(DEFAULT_SHAPES)})",
    )
    parser.add_argument(
        "--hidden",
        nargs="+",
        type=int,
        default=list(DEFAULT_HIDDEN),
        help="LSTM widths timed at the first shape (default: 96 64 48)",
    )
    parser.add_argument("--threads", type=int, default=1, help="torch threads (default: 1)")
    parser.add_argument("--repeats", type=int, default=3, help="timed steps per case (best)")
    parser.add_argument(
        "--epoch-sequence-steps",
        type=int,
        default=200 * 461,
        help="sequence-steps per epoch for the s/epoch column (default 200 x 461)",
    )
    args = parser.parse_args(argv)
    check_output(parser, args.json, args.force)
    if min(args.hidden) < 1 or args.repeats < 1 or args.threads < 1:
        parser.error("--hidden, --repeats and --threads must be >= 1")
    torch.set_num_threads(args.threads)
    model = preset("table1", "mlp").model
    layers, width, mask = model.lstm_layers, model.lstm_hidden, model.mask()
    cases = [(width, b, t) for b, t in args.shapes]
    ref_b, ref_t = args.shapes[0]
    cases += [(h, ref_b, ref_t) for h in args.hidden if h != width]
    rows = []
    for hidden, batch, steps in cases:
        seconds = time_step(layers, hidden, mask, batch, steps, args.repeats)
        per_epoch = seconds * args.epoch_sequence_steps / (batch * steps)
        rows.append(
            {
                "hidden": hidden,
                "batch": batch,
                "steps": steps,
                "s_per_step": seconds,
                "s_per_epoch": per_epoch,
            }
        )
        print(
            f"{layers}x{hidden} {batch}x{steps}: {seconds:.3f} s/step, "
            f"{per_epoch:.2f} s/epoch-equivalent",
            flush=True,
        )
    for row in rows:
        row["speedup"] = rows[0]["s_per_epoch"] / row["s_per_epoch"]
    result = {
        "lstm_layers": layers,
        "preset_hidden": width,
        "torch_threads": torch.get_num_threads(),
        "epoch_sequence_steps": args.epoch_sequence_steps,
        "cases": rows,
    }
    write_result(args.json, result)
    print_result(
        {f"{r['hidden']} {r['batch']}x{r['steps']}": r["speedup"] for r in rows}, 16, ".2f"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
