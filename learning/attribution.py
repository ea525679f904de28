"""The attribution matrix of the LSTM (paper, Experiment results, Attribution matrix).

For each time step t of each rollout, with the LSTM's inputs x (the 24 normalised joint inputs,
the 32 image features, and every layer's previous h and c) and outputs y (24):

    A_ij(t) = | dy_i/dx_j (t) * dx_j/dt (t) |,   dx_j/dt by backward difference (x_t - x_{t-1}) / dt

averaged over all time steps and rollouts; for h and c only the maximum over a layer's elements
(of the averaged matrix) is kept, one column per layer; each row is divided by its maximum. The
Jacobian is exact (autograd through one step of the network). Inputs and outputs are in the
network's normalised units.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

from learning.models import Policy

DT = 0.02  # s, one 50 Hz step


def column_labels(layers: int) -> list[str]:
    joints = [f"{k}{j}" for k in ("θ", "ω", "τ") for j in range(8)]
    image = [f"z{j}" for j in range(32)]
    return (
        joints + image + [f"h{k + 1}" for k in range(layers)] + [f"c{k + 1}" for k in range(layers)]
    )


def row_labels() -> list[str]:
    return [f"{k}{j}" for k in ("θ", "ω", "τ") for j in range(8)]


def _step_function(policy: Policy):
    """y = f(x, z, h_1..h_L, c_1..c_L) for one step, all in normalised units."""
    layers = policy.lstm.layers
    hidden = policy.cfg.lstm_hidden
    mask = policy.lstm.mask

    def f(x, z, *hc):
        L = len(layers)
        hs, cs = hc[:L], hc[L:]
        inp = x
        for k, lstm in enumerate(layers):
            parts = torch.cat([inp, z], dim=-1) if mask[k] else inp
            gates = (
                parts @ lstm.weight_ih_l0.t()
                + lstm.bias_ih_l0
                + hs[k] @ lstm.weight_hh_l0.t()
                + lstm.bias_hh_l0
            )
            i, fg, g, o = gates.split(hidden, dim=-1)
            c = torch.sigmoid(fg) * cs[k] + torch.sigmoid(i) * torch.tanh(g)
            inp = torch.sigmoid(o) * torch.tanh(c)
        out_in = torch.cat([inp, z], dim=-1) if mask[-1] else inp
        return policy.lstm.output(out_in)

    return f


def rollout_attribution(policy: Policy, features: np.ndarray, frames: np.ndarray):
    """Sum over t >= 1 of |dy/dx * dx/dt| per input element, and the number of steps.

    The network is first run step by step to get every step's inputs (including the previous
    h and c); then the one-step function is evaluated for all steps as one batch, and 24
    backward passes (one per output) give every step's Jacobian rows at once (the steps are
    independent given their inputs).
    """
    policy.eval()
    L = len(policy.lstm.layers)
    with torch.no_grad():
        z_all = policy.encode(torch.as_tensor(frames))
        if policy.cfg.image_frames == "first":  # what the policy saw (Policy.forward)
            z_all = z_all[:1].expand_as(z_all)
        x_all = (torch.as_tensor(features) - policy.in_mean) / policy.in_std
        state = policy.initial_state(1)
        hs, cs = [], []
        for t in range(len(features)):
            hs.append(torch.stack([h[0] for h, _ in state]))
            cs.append(torch.stack([c[0] for _, c in state]))
            _, state = policy.step(
                torch.as_tensor(features[t])[None], None, state, features=z_all[t][None]
            )
    h_prev = torch.stack(hs, dim=1)  # (L, T, H)
    c_prev = torch.stack(cs, dim=1)
    inputs = [
        x_all.clone(),
        z_all.clone(),
        *[h_prev[k].clone() for k in range(L)],
        *[c_prev[k].clone() for k in range(L)],
    ]
    for tensor in inputs:
        tensor.requires_grad_(True)
    y = _step_function(policy)(*inputs)  # (T, 24)
    rates = [(v[1:] - v[:-1]).abs().detach() / DT for v in inputs]  # backward difference
    total = [torch.zeros(24, v.shape[1]) for v in inputs]
    for i in range(24):
        grads = torch.autograd.grad(y[:, i].sum(), inputs, retain_graph=True)
        for k, (g, rate) in enumerate(zip(grads, rates, strict=True)):
            total[k][i] = (g[1:].abs() * rate).sum(dim=0)
    return [t.numpy() for t in total], len(features) - 1


def _collapse(blocks: list[np.ndarray], layers: int) -> np.ndarray:
    """(24, 24 | 32 | L columns of h | L columns of c): each layer's h and c by its maximum."""
    joints, image = blocks[0], blocks[1]
    h = [b.max(axis=1) for b in blocks[2 : 2 + layers]]
    c = [b.max(axis=1) for b in blocks[2 + layers :]]
    return np.concatenate([joints, image, np.stack(h, axis=1), np.stack(c, axis=1)], axis=1)


def attribution_matrix(
    policy: Policy, rollouts: list[Path], progress: bool = True, stop=None
) -> np.ndarray | None:
    from tqdm import tqdm

    total, steps = None, 0
    for path in tqdm(rollouts, desc="attribution", disable=not progress):
        if stop is not None and stop():
            return None  # stopped by a signal
        data = np.load(path)
        part, n = rollout_attribution(policy, data["features"], data["frames"])
        total = part if total is None else [a + b for a, b in zip(total, part, strict=True)]
        steps += n
    if total is None or steps <= 0:
        raise ValueError("no rollout steps to attribute")
    mean = _collapse([t / steps for t in total], len(policy.lstm.layers))
    return mean / np.maximum(mean.max(axis=1, keepdims=True), 1e-30)


def plot_matrix(matrix: np.ndarray, layers: int, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols, rows = column_labels(layers), row_labels()
    fig, ax = plt.subplots(figsize=(max(10, 0.2 * len(cols)), 4.2))
    im = ax.imshow(matrix, aspect="auto", cmap="viridis", vmin=0, vmax=1)
    ax.set_xticks(range(len(cols)), cols, fontsize=6, rotation=90)
    ax.set_yticks(range(len(rows)), rows, fontsize=6)
    for x in (7.5, 15.5, 23.5, 55.5, 55.5 + layers):
        ax.axvline(x, color="w", lw=0.8)
    for y in (7.5, 15.5):
        ax.axhline(y, color="w", lw=0.8)
    ax.set_xlabel("input: joints (θ, ω, τ) | image features z | LSTM h | LSTM c")
    ax.set_ylabel("output")
    ax.set_title(title, fontsize=9)
    fig.colorbar(im, ax=ax, fraction=0.02)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    from learning.checkpoint import CheckpointError
    from learning.runner import PolicyRunner

    parser = argparse.ArgumentParser(
        prog="bilateral-attribution",
        description="The paper's attribution matrix of the LSTM over evaluation rollouts.",
    )
    parser.add_argument("--policy", type=Path, required=True, help="checkpoint (RUN/best.pt)")
    parser.add_argument(
        "--rollouts",
        type=Path,
        required=True,
        help="rollout .npz files or a directory (bilateral-eval's rollouts/...)",
    )
    parser.add_argument("--out", type=Path, required=True, help="output directory")
    parser.add_argument("--force", action="store_true", help="overwrite an existing OUT matrix")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    if (args.out / "attribution.npy").exists() and not args.force:
        parser.exit(
            2,
            f"bilateral-attribution: error: {args.out / 'attribution.npy'} exists; pass --force "
            "to overwrite\n",
        )
    try:
        runner = PolicyRunner.load(args.policy)
    except CheckpointError as exc:
        print(f"bilateral-attribution: error: {exc}", file=sys.stderr)
        return 2
    if not runner.family.attribution:
        print(
            f"bilateral-attribution: error: {args.policy}: a policy of the "
            f"{runner.family.name!r} family; the attribution matrix reads the LSTM's layers "
            "and states and applies to the 'lstm' family only",
            file=sys.stderr,
        )
        return 2
    policy = runner.policy
    files = sorted(args.rollouts.rglob("*.npz")) if args.rollouts.is_dir() else [args.rollouts]
    if not files or not files[0].exists():
        print(
            f"bilateral-attribution: error: {args.rollouts}: no rollout .npz files", file=sys.stderr
        )
        return 2
    from bilateral.signals import graceful_stop

    try:
        with graceful_stop() as stop:
            matrix = attribution_matrix(policy, files, progress=not args.no_progress, stop=stop)
    except (ValueError, KeyError, OSError) as exc:
        print(f"bilateral-attribution: error: {args.rollouts}: {exc}", file=sys.stderr)
        return 2
    if matrix is None:
        print(
            f"bilateral-attribution: stopped by {stop.signal_name}; nothing written",
            file=sys.stderr,
        )
        return 130
    args.out.mkdir(parents=True, exist_ok=True)
    np.save(args.out / "attribution.npy", matrix)
    layers = policy.cfg.lstm_layers
    mask = "".join("1" if m else "0" for m in policy.cfg.mask())
    plot_matrix(
        matrix,
        layers,
        args.out / "attribution.png",
        f"attribution matrix, {policy.cfg.encoder}, image input mask {mask} "
        f"({len(files)} rollouts)",
    )
    image_share = matrix[:, 24:56].max(axis=1).mean()
    print(
        f"{len(files)} rollouts; mean over outputs of the largest image-feature attribution: "
        f"{image_share:.3f} (1 = as large as the row's largest input)"
    )
    print(f"wrote {args.out / 'attribution.npy'}, {args.out / 'attribution.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
