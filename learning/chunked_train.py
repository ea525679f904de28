"""Training of the chunked transformer (family ``chunked``): independent windows, in parallel.

A training sample is one (sequence, step t) of the training set that learning.dataset builds
for every family (the same low-pass filter, 10 phase offsets, normalisation and padding): the
follower's features at t with the paper's input noise (variance ``input_noise_var`` before
normalisation; ``input_noise_space = "normalised"``: after it), the camera frame of t, and the
chunk target = the leader at t+1 .. t+k, i.e. ``targets[t : t+k]`` (``targets[t]`` is the
leader at t+1), masked where t+j lies past the sequence's real length (the padding is not
imitated). The loss is the L1 (ACT's; or the MSE, ``command_loss``) of the normalised chunk
over the loss features (joint 2 excluded, as for the LSTM), averaged over the unmasked
entries.

Deterministic for a seed and thread count: the epoch's samples come from
``seeds.stream(seed, epoch)``, each step's input noise from ``seeds.noise_seed``, there is no
dropout by default, and frames are gathered with index_select (learning.models.gather_rows).
"""

from __future__ import annotations

import math

import numpy as np
import torch

from learning.config import ConfigError
from learning.dataset import TrainingSet
from learning.devices import Distributed
from learning.trainer import LOSS_FEATURES, Trainer
from robot_model import seeds


def valid_samples(data: TrainingSet, split: str) -> np.ndarray:
    """(N, 2) (row, step) of every step of ``split``'s sequences inside its real length."""
    rows = data.subset(split)
    pairs = [
        np.stack([np.full(m, r), np.arange(m)], 1)
        for r in rows
        for m in [min(int(data.lengths[r]), data.seq_len)]
    ]
    return np.concatenate(pairs) if pairs else np.zeros((0, 2), np.int64)


def fit_skip(data: TrainingSet, norm: dict) -> tuple[np.ndarray, np.ndarray]:
    """Per feature, the least-squares line from the normalised input at step t to the
    normalised target at t (the leader at t + 1) over the valid training steps: (gain, bias)
    of ChunkedConfig.residual's skip."""
    pairs = valid_samples(data, "train")
    x = (data.inputs[pairs[:, 0], pairs[:, 1]] - norm["in_mean"]) / norm["in_std"]
    y = (data.targets[pairs[:, 0], pairs[:, 1]] - norm["out_mean"]) / norm["out_std"]
    xc, yc = x - x.mean(0), y - y.mean(0)
    gain = (xc * yc).mean(0) / np.maximum((xc**2).mean(0), 1e-12)
    return gain, y.mean(0) - gain * x.mean(0)


def chunk_targets(
    targets: torch.Tensor, lengths: torch.Tensor, rows: torch.Tensor, steps: torch.Tensor, k: int
) -> tuple[torch.Tensor, torch.Tensor]:
    """The chunk targets of samples (rows[b], steps[b]): ``targets[rows[b], steps[b] + j]`` for
    j < k -> (B, k, 24), and the mask (B, k), 1 where steps[b] + j < lengths[rows[b]] (inside
    the real sequence; the index is clamped into the padded length where it is not)."""
    seq_len = targets.shape[1]
    t = steps[:, None] + torch.arange(k, device=targets.device)
    mask = (t < lengths[rows][:, None].clamp(max=seq_len)).float()
    return targets[rows[:, None], t.clamp(max=seq_len - 1)], mask


def masked_chunk_loss(
    pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor, kind: str = "l1"
) -> torch.Tensor:
    """L1 (or MSE) of normalised chunks (B, k, 24) over the loss features and unmasked steps."""
    idx = torch.tensor(LOSS_FEATURES, device=pred.device)
    diff = pred.index_select(-1, idx) - target.index_select(-1, idx)
    err = (diff.abs() if kind == "l1" else diff**2).mean(-1)
    return (err * mask).sum() / mask.sum().clamp(min=1.0)


class ChunkTrainer(Trainer):
    """One training run of the chunked family in ``out``; saving, logging, the wall budget and
    ``--resume`` are the base :class:`learning.train.Trainer`'s."""

    def __init__(
        self,
        config,
        data: TrainingSet,
        out,
        device: torch.device,
        dist: Distributed | None = None,
        resume: bool = False,
    ) -> None:
        from learning.chunked import ChunkedTransformer

        self._setup(
            config, data, out, device, dist, resume, lambda: ChunkedTransformer(config.model)
        )
        if config.model.residual and not resume:
            gain, bias = fit_skip(data, self.norm)
            self.policy.skip_gain.copy_(torch.as_tensor(gain, dtype=torch.float32))
            self.policy.skip_bias.copy_(torch.as_tensor(bias, dtype=torch.float32))
        cfg = config.train
        # fused: one kernel for every parameter, about 1.6x the steps/s of the per-tensor loop
        # on 2 CPU cores (BENCHMARKS.md); the same update rule.
        self.optimizer = torch.optim.AdamW(
            self.policy.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay, fused=True
        )
        if resume:
            self.optimizer.load_state_dict(self._resume_state["optimizer"])
        self.lengths = torch.as_tensor(data.lengths, device=device)
        self.train_samples = valid_samples(data, "train")
        val = valid_samples(data, "val")
        if len(self.train_samples) < self.global_batch:
            raise ConfigError(
                f"{len(self.train_samples)} training samples are fewer than one global batch "
                f"({cfg.batch_size} x {self.dist.world} ranks); collect more demonstrations or "
                "lower the batch size"
            )
        val = val if len(val) else self.train_samples
        pick = seeds.stream(cfg.seed, 1 << 20).permutation(len(val))[: cfg.val_samples]
        self.val_samples = val[np.sort(pick)]

    # ------------------------------------------------------------------------------ steps
    @property
    def global_batch(self) -> int:
        """Samples per optimiser step over every rank (``batch_size`` per rank)."""
        return self.config.train.batch_size * self.dist.world

    def steps_per_epoch(self) -> int:
        cfg = self.config.train
        n = cfg.samples_per_epoch or len(self.train_samples)
        return max(1, n // self.global_batch)

    def learning_rate(self, epoch: int, step: int) -> float:
        """Linear warm-up over ``warmup_steps``, then cosine to 0 at the run's last step
        (``lr_schedule = "cosine"``) or constant; a function of the global step only, so
        ``--resume`` continues the schedule exactly."""
        cfg = self.config.train
        total = cfg.epochs * self.steps_per_epoch()
        k = epoch * self.steps_per_epoch() + step
        scale = 1.0
        if cfg.lr_schedule == "cosine":
            scale = 0.5 * (1.0 + math.cos(math.pi * min(k, total) / max(total, 1)))
        if cfg.warmup_steps and k < cfg.warmup_steps:
            scale *= (k + 1) / cfg.warmup_steps
        return cfg.lr * scale

    def epoch_order(self, epoch: int) -> np.ndarray:
        """The epoch's samples, (steps x batch, 2) rows of (sequence, step), without
        replacement within an epoch (``samples_per_epoch`` larger than the set repeats it)."""
        cfg = self.config.train
        gen = seeds.stream(cfg.seed, epoch)
        n = self.steps_per_epoch() * self.global_batch
        reps = -(-n // len(self.train_samples))
        order = np.concatenate([gen.permutation(len(self.train_samples)) for _ in range(reps)])
        return self.train_samples[order[:n]]

    def _predict(self, samples: np.ndarray, noise: torch.Tensor | None):
        rows = torch.as_tensor(samples[:, 0], device=self.device)
        steps = torch.as_tensor(samples[:, 1], device=self.device)
        x = self.inputs[rows, steps]
        if noise is not None:
            x = x + noise
        frame_ids, inverse = torch.unique(self.image_index[rows, steps], return_inverse=True)
        from learning.models import gather_rows

        image_in = self.policy.image_input(self.frames[frame_ids])
        image_in = gather_rows(image_in.flatten(1), inverse).reshape(
            len(samples), *image_in.shape[1:]
        )
        pred = self.policy.forward_normalised(self.policy.normalise(x), image_in)
        y, mask = chunk_targets(self.targets, self.lengths, rows, steps, self.config.model.chunk)
        return pred, self.policy.normalise_target(y), mask

    def input_noise(self, epoch: int, step: int, n: int) -> torch.Tensor:
        """The step's (n, 24) input noise [the features' units], from (seed, epoch, step):
        variance ``input_noise_var`` before normalisation, or after it
        (``input_noise_space = "normalised"``: each feature's std times 0.1 at 0.01)."""
        cfg = self.config.train
        gen = torch.Generator().manual_seed(seeds.noise_seed(cfg.seed, epoch, step))
        noise = torch.randn((n, 24), generator=gen) * math.sqrt(cfg.input_noise_var)
        if cfg.input_noise_space == "normalised":
            noise = noise * self.policy.in_std.cpu()
        return noise.to(self.device)

    def train_step(self, epoch: int, step: int, order: np.ndarray | None = None) -> float:
        """One optimiser step on the epoch's ``step``-th global batch; returns its loss.

        Under ``torchrun`` every rank draws the same global batch and its noise and takes its
        own slice; the loss is the slice's masked sum over the global batch's mask count, and
        the gradients are summed over the ranks before clipping, so N ranks take the step of
        one process with an N-times batch."""
        cfg = self.config.train
        order = self.epoch_order(epoch) if order is None else order
        batch = order[step * self.global_batch : (step + 1) * self.global_batch]
        noise = self.input_noise(epoch, step, len(batch))
        mine = slice(self.dist.rank * cfg.batch_size, (self.dist.rank + 1) * cfg.batch_size)
        self.policy.train()
        pred, target, mask = self._predict(batch[mine], noise[mine])
        if self.dist.world == 1:
            loss = masked_chunk_loss(pred, target, mask, cfg.command_loss)
        else:
            count = self._sum_across_ranks(mask.sum().detach()).clamp(min=1.0)
            loss = masked_chunk_loss(pred, target, mask, cfg.command_loss) * (
                mask.sum().clamp(min=1.0) / count
            )
        for group in self.optimizer.param_groups:
            group["lr"] = self.learning_rate(epoch, step)
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if self.dist.world > 1:
            for p in self.policy.parameters():
                if p.grad is not None:
                    p.grad = self._sum_across_ranks(p.grad)
            loss = self._sum_across_ranks(loss.detach())
        limit = cfg.grad_clip_norm if cfg.grad_clip_norm > 0 else math.inf
        self.last_grad_norm = float(torch.nn.utils.clip_grad_norm_(self.policy.parameters(), limit))
        self.optimizer.step()
        return float(loss.detach())

    @staticmethod
    def _sum_across_ranks(value: torch.Tensor) -> torch.Tensor:
        import torch.distributed as dist

        value = value.clone()
        dist.all_reduce(value)
        return value

    def train_epoch(self, epoch: int) -> float:
        order = self.epoch_order(epoch)
        steps = self.steps_per_epoch()
        total, norms = 0.0, []
        for s in range(steps):
            total += self.train_step(epoch, s, order)
            norms.append(self.last_grad_norm)
        self.epoch_grad_norms = norms
        return total / steps

    @torch.no_grad()
    def validation_loss(self) -> float:
        """The chunk loss (``command_loss``, normalised) over the fixed validation draw."""
        self.policy.eval()
        losses, weights = [], []
        for start in range(0, len(self.val_samples), 256):
            part = self.val_samples[start : start + 256]
            pred, target, mask = self._predict(part, None)
            losses.append(
                float(masked_chunk_loss(pred, target, mask, self.config.train.command_loss))
            )
            weights.append(float(mask.sum()))
        return float(np.average(losses, weights=weights))
