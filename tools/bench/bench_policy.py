"""Benchmark the policy: one inference step, full-sequence training, and the autonomous loop.

    python tools/bench/bench_policy.py --json FILE [--force] [--preset paper]
    python tools/bench/bench_policy.py --family chunked --threads 2 --json FILE

The chunked family (``--family chunked``, its ``cpu`` preset): ``step_latency_ms`` of one 50 Hz
step through :class:`learning.chunked.ChunkStepper` (a chunk predicted and blended, batch 1)
per encoder and image entry, ``train_samples_per_s`` of its trainer on a synthetic training set
of the demo's shape, and ``autonomous_realtime_factor``; the LSTM's step at its ``cpu`` preset
is measured in the same run as the baseline (``lstm_cpu_step_latency_ms``).

- ``step_latency_ms``: one 50 Hz policy step (encoder + LSTM, batch 1) with ``Policy.step``
  (concatenated weights, one addmm per layer), against a straightforward step through the six
  ``nn.LSTM`` modules (``step_speedup_vs_naive``), both with the same weights and outputs.
- ``train_steps_per_s``: training steps per second on full sequences (each layer one fused
  ``nn.LSTM`` call), against the same network run as a per-timestep ``LSTMCell`` loop
  (``train_speedup_vs_cell_loop``). Batch 16 sequences of 475 steps (9.5 s at 50 Hz, the
  padded length of the collected demonstrations), precomputed image features (the encoder
  costs the same in both).
- ``autonomous_realtime_factor``: ``bilateral-run`` (physics, follower controller, 500 Hz
  filter, camera, policy) with the preset's network, simulated over wall time.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import torch  # noqa: E402

from learning.config import preset  # noqa: E402
from learning.models import Policy  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # run from a checkout
from tools.bench.bench_output import add_output_flags, check_output, print_result, write_result  # noqa: E402


def _best(fn, repeats: int, inner: int, warmup: int = 3) -> float:
    for _ in range(warmup):
        fn()
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(inner):
            fn()
        best = min(best, (time.perf_counter() - t0) / inner)
    return best


def naive_step(policy: Policy, joints, image, state):
    """Encoder, then each nn.LSTM module called on a length-1 sequence."""
    z = policy.encode(image)
    x = ((joints - policy.in_mean) / policy.in_std)[:, None, :]
    new_state = []
    for k, lstm in enumerate(policy.lstm.layers):
        inp = torch.cat([x, z[:, None, :]], dim=-1) if policy.lstm.mask[k] else x
        h, c = state[k]
        x, (h, c) = lstm(inp, (h[None], c[None]))
        new_state.append((h[0], c[0]))
    out_in = torch.cat([x[:, 0], z], dim=-1) if policy.lstm.mask[-1] else x[:, 0]
    return policy.lstm.output(out_in) * policy.out_std + policy.out_mean, new_state


def bench_step(policy: Policy) -> dict:
    joints = torch.randn(1, 24)
    image = torch.randint(0, 255, (1, 64, 64, 3), dtype=torch.uint8)
    state = policy.initial_state(1)
    with torch.inference_mode():
        ours = _best(lambda: policy.step(joints, image, state), 5, 30)
        naive = _best(lambda: naive_step(policy, joints, image, state), 5, 30)
        a, _ = policy.step(joints, image, state)
        b, _ = naive_step(policy, joints, image, state)
        agree = float((a - b).abs().max())
    return {
        "step_latency_ms": ours * 1e3,
        "naive_step_latency_ms": naive * 1e3,
        "step_speedup_vs_naive": naive / ours,
        "step_fraction_of_20ms": ours / 0.02,
        "step_outputs_max_diff": agree,
    }


class CellLoop(torch.nn.Module):
    """The same stacked network as EachLayerLSTM, one LSTMCell call per layer and time step."""

    def __init__(self, lstm) -> None:
        super().__init__()
        self.mask = lstm.mask
        self.cells = torch.nn.ModuleList(
            torch.nn.LSTMCell(layer.input_size, layer.hidden_size) for layer in lstm.layers
        )
        self.output = torch.nn.Linear(lstm.output.in_features, 24)

    def forward(self, joints, features):
        b, t, _ = joints.shape
        state = [
            (joints.new_zeros(b, c.hidden_size), joints.new_zeros(b, c.hidden_size))
            for c in self.cells
        ]
        outs = []
        for step in range(t):
            x, z = joints[:, step], features[:, step]
            for k, cell in enumerate(self.cells):
                inp = torch.cat([x, z], dim=-1) if self.mask[k] else x
                state[k] = cell(inp, state[k])
                x = state[k][0]
            outs.append(self.output(torch.cat([x, z], dim=-1) if self.mask[-1] else x))
        return torch.stack(outs, dim=1)


def bench_train(policy: Policy, batch: int = 16, steps: int = 475) -> dict:
    joints = torch.randn(batch, steps, 24)
    features = torch.randn(batch, steps, 32)
    target = torch.randn(batch, steps, 24)
    fused, loop = policy.lstm, CellLoop(policy.lstm)

    def step(model, forward):
        opt = torch.optim.Adam(model.parameters(), lr=1e-3)

        def run():
            opt.zero_grad()
            loss = torch.mean((forward(joints, features) - target) ** 2)
            loss.backward()
            opt.step()

        return run

    t_fused = _best(step(fused, lambda j, f: fused(j, f)[0]), 3, 2, warmup=1)
    t_loop = _best(step(loop, loop), 2, 1, warmup=1)
    return {
        "train_steps_per_s": 1.0 / t_fused,
        "cell_loop_train_steps_per_s": 1.0 / t_loop,
        "train_speedup_vs_cell_loop": t_loop / t_fused,
        "train_batch": batch,
        "train_sequence_steps": steps,
    }


def bench_autonomous(policy: Policy, steps: int = 475) -> dict:
    from learning.autonomous import run_policy

    state = {"seq_len": steps, "builder": {}}
    policy.fuse()
    run_policy(policy, state | {"seq_len": 10}, 2.0)  # warm-up (GL context, caches)
    t0 = time.perf_counter()
    result = run_policy(policy, state, 2.0)
    wall = time.perf_counter() - t0
    return {
        "autonomous_realtime_factor": result.report["duration_s"] / wall,
        "autonomous_simulated_s": result.report["duration_s"],
    }


def bench_chunked(preset_name: str = "cpu") -> dict:
    """The chunked family's step, training throughput and autonomous loop (module docstring)."""
    import numpy as np

    from learning.chunked import ChunkedTransformer, ChunkStepper, chunked_preset

    result = {}
    features = np.random.default_rng(0).normal(0, 1, 24)
    frame = np.random.default_rng(1).integers(0, 256, (64, 64, 3), dtype=np.uint8)
    for encoder, key in (("mlp", "mlp"), ("spatial-softmax", "ss")):
        for each, entry in ((True, "tokens"), (False, "first")):
            policy = ChunkedTransformer(chunked_preset(preset_name, encoder, each).model).eval()
            stepper = ChunkStepper([policy])
            with torch.inference_mode():
                latency = _best(lambda s=stepper: s.act(features, frame), 5, 40)
            result[f"{key}_{entry}_step_latency_ms"] = latency * 1e3
    lstm = Policy(preset("cpu", "mlp").model).eval()
    lstm.fuse()
    result["lstm_cpu_step_latency_ms"] = bench_step(lstm)["step_latency_ms"]
    result.update(_chunked_train_rate(preset_name))
    from learning.autonomous import run_policy

    policy = ChunkedTransformer(chunked_preset(preset_name).model).eval()
    state = {"seq_len": 475, "builder": {}, "family": "chunked", "config": {}}
    run_policy(policy, state | {"seq_len": 10}, 2.0)  # warm-up (GL context, caches)
    t0 = time.perf_counter()
    run = run_policy(policy, state, 2.0)
    result["autonomous_realtime_factor"] = run.report["duration_s"] / (time.perf_counter() - t0)
    return result


def _chunked_train_rate(preset_name: str, steps: int = 20) -> dict:
    """Training samples/s of the chunked trainer per encoder on a synthetic training set of
    the demo's shape (120 sequences of 475 steps, a frame per step)."""
    import tempfile

    import numpy as np

    from learning.chunked import chunked_preset
    from learning.chunked_train import ChunkTrainer
    from learning.dataset import TrainingSet

    rng = np.random.default_rng(0)
    n, t = 120, 475
    frames = rng.integers(0, 256, (n * t // 10, 64, 64, 3), dtype=np.uint8)
    data = TrainingSet(
        inputs=rng.normal(0, 1, (n, t, 24)).astype(np.float32),
        targets=rng.normal(0, 1, (n, t, 24)).astype(np.float32),
        image_index=rng.integers(0, len(frames), (n, t)),
        frames=frames,
        lengths=np.full(n, t),
        split=np.array(["train"] * (n - 10) + ["val"] * 10),
        episode=np.arange(n) // 10,
        offset=np.arange(n) % 10,
        seq_len=t,
    )
    out = {}
    for encoder, key in (("mlp", "mlp"), ("spatial-softmax", "ss")):
        config = chunked_preset(preset_name, encoder)
        with tempfile.TemporaryDirectory() as tmp:
            trainer = ChunkTrainer(config, data, Path(tmp), torch.device("cpu"))
            order = trainer.epoch_order(0)
            for s in range(3):
                trainer.train_step(0, s, order)
            t0 = time.perf_counter()
            for s in range(3, 3 + steps):
                trainer.train_step(0, s, order)
            seconds = (time.perf_counter() - t0) / steps
        out[f"{key}_train_samples_per_s"] = config.train.batch_size / seconds
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Benchmark the policy.")
    add_output_flags(parser)
    parser.add_argument("--preset", default=None, help="lstm: paper (default), cpu or smoke; "
                        "chunked: cpu (default), table, gpu or smoke")  # fmt: skip
    parser.add_argument("--family", default="lstm", choices=["lstm", "chunked"])
    parser.add_argument("--threads", type=int, default=None, help="torch threads (default: all)")
    args = parser.parse_args(argv)
    check_output(parser, args.json, args.force)
    if args.threads:
        torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    if args.family == "chunked":
        name = args.preset or "cpu"
        result = {"family": "chunked", "preset": name, "torch_threads": torch.get_num_threads()}
        result.update(bench_chunked(name))
        write_result(args.json, result)
        print_result(result, 44, ".4g")
        return 0
    args.preset = args.preset or "paper"
    if args.preset not in ("paper", "cpu", "smoke"):
        parser.error(f"--preset: the lstm family's are paper, cpu, smoke; got {args.preset!r}")
    result = {"preset": args.preset, "torch_threads": torch.get_num_threads()}
    for encoder in ("mlp", "spatial-softmax"):
        policy = Policy(preset(args.preset, encoder).model).eval()
        policy.fuse()
        step = bench_step(policy)
        key = "" if encoder == "mlp" else "spatial_softmax_"
        result.update({f"{key}{k}": v for k, v in step.items()})
    policy = Policy(preset(args.preset, "mlp").model)
    result.update(bench_train(policy))
    result.update(bench_autonomous(Policy(preset(args.preset, "mlp").model).eval()))
    write_result(args.json, result)
    print_result(result, 44, ".4g")
    return 0


if __name__ == "__main__":
    sys.exit(main())
