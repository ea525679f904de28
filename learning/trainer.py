"""Training (paper, Training): MSE on denormalised outputs without joint 2, Adam lr 0.001,
batch 16, Gaussian input noise of variance 0.01 added before normalisation at each step.

Deterministic on the CPU for a given seed: the epoch's permutation and each step's noise come
from generators seeded by (seed, epoch, step), so ``--resume`` continues exactly where the run
stopped. Runs unchanged under ``torchrun --nproc_per_node N`` (DistributedDataParallel, gloo on
the CPU, nccl on CUDA): every rank draws the same global batch of N x batch_size sequences and
its noise, and trains on its own slice, so N ranks equal one process with an N-times batch.
"""

from __future__ import annotations

import csv
import hashlib
import json
import math
import time
from pathlib import Path

import numpy as np
import torch

from learning.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from learning.config import (
    DEFAULT_FAMILY,
    IMAGE_FEATURES,
    SPEED_ONLY_TRAIN_FIELDS,
    Config,
    ConfigError,
)
from learning.dataset import TrainingSet
from learning.devices import Distributed, require_compiler
from learning.models import Policy, TrainingInputs
from robot_model import seeds

__all__ = ["CheckpointError", "ConfigError", "Trainer", "masked_mse"]

#: Features left out of the loss: joint 2 (locked) theta, omega, tau (paper, Training).
EXCLUDED = (2, 10, 18)
LOSS_FEATURES = tuple(k for k in range(24) if k not in EXCLUDED)


def normalisation(ts: TrainingSet, floor: float) -> dict:
    """Mean and std of inputs and targets over the valid (unpadded) training samples."""
    rows = ts.subset("train")
    valid_in, valid_out = [], []
    for r in rows:
        m = min(int(ts.lengths[r]), ts.seq_len)
        valid_in.append(ts.inputs[r, :m])
        valid_out.append(ts.targets[r, :m])
    x, y = np.concatenate(valid_in), np.concatenate(valid_out)
    return {
        "in_mean": x.mean(0),
        "in_std": np.maximum(x.std(0), floor),
        "out_mean": y.mean(0),
        "out_std": np.maximum(y.std(0), floor),
    }


def dataset_fingerprint(ts: TrainingSet) -> str:
    h = hashlib.sha256()
    for f in ts.files:
        h.update(Path(f).name.encode())
        h.update(str(Path(f).stat().st_size).encode())
    return h.hexdigest()[:16]


def clip_windows(x, image_index, y, starts: np.ndarray, length: int, *per_step):
    """Each sequence b cut to its window [starts[b], starts[b] + length) (random temporal
    clipping): inputs (B, T, 24), image indices (B, T), targets (B, T, 24), and any further
    per-step tensors (B, T, ...) given, e.g. the future targets (cut after they were taken from
    the whole sequence) or the image-feature noise; a None among them stays None."""
    t = torch.as_tensor(starts, device=x.device)[:, None] + torch.arange(length, device=x.device)
    features = t[..., None].expand(-1, -1, x.shape[-1])
    clipped = (x.gather(1, features), image_index.gather(1, t), y.gather(1, features))
    rows = torch.arange(x.shape[0], device=x.device)[:, None]
    return (*clipped, *(None if e is None else e[rows, t] for e in per_step))


def future_targets(targets: torch.Tensor, steps: tuple[int, ...]) -> torch.Tensor:
    """(B, T, 24) next-step targets -> (B, T, H, 24): at [:, t, j] the leader's features
    ``steps[j]`` samples after sample t, i.e. ``targets[:, t + steps[j] - 1]`` (targets[t] is
    the leader at t + 1); past the padded end, the last value (the padding's own rule)."""
    t = torch.arange(targets.shape[1], device=targets.device)
    idx = torch.stack([(t + h - 1).clamp(max=targets.shape[1] - 1) for h in steps], 1)
    return targets[:, idx]


def masked_mse(
    pred: torch.Tensor,
    target: torch.Tensor,
    step_weight: torch.Tensor | None = None,
    kind: str = "mse",
) -> torch.Tensor:
    """MSE over the loss features (B, T, ..., 24); with ``step_weight`` (B, T) of 0/1, over
    the steps of weight 1 only (all ones: the plain MSE). ``kind`` "l1": the mean absolute
    error instead (TrainConfig.command_loss)."""
    idx = torch.tensor(LOSS_FEATURES, device=pred.device)
    diff = pred.index_select(-1, idx) - target.index_select(-1, idx)
    err = diff.abs() if kind == "l1" else diff**2
    if step_weight is None:
        return torch.mean(err)
    per_step = err.flatten(2).mean(-1)
    return (per_step * step_weight).sum() / step_weight.sum().clamp(min=1.0)


class Trainer:
    """One training run in ``out`` (see module docstring)."""

    def __init__(
        self,
        config: Config,
        data: TrainingSet,
        out: Path,
        device: torch.device,
        dist: Distributed | None = None,
        resume: bool = False,
    ) -> None:
        self._setup(config, data, out, device, dist, resume, lambda: Policy(config.model))
        if config.train.encoder_compile:
            require_compiler()
        self.policy.set_training_encoder(
            config.train.encoder_chunk_frames,
            config.train.encoder_compile,
            round_bf16=config.train.encoder_bf16_emulated,
        )
        if self.dist.world > 1:
            from torch.nn.parallel import DistributedDataParallel

            self.model = DistributedDataParallel(
                self.policy, device_ids=[device.index] if device.type == "cuda" else None
            )
        self.optimizer = torch.optim.Adam(self.policy.parameters(), lr=config.train.lr)
        if resume:
            self.optimizer.load_state_dict(self._resume_state["optimizer"])
        self.step_weight = None
        if config.train.skip_decoy_leg:
            if data.decoy_steps is None or not data.decoy_steps.any():
                raise ConfigError(
                    "skip_decoy_leg: the data hold no detoured demonstrations "
                    "(bilateral-collect --detour-probability; episode attribute detour_until_s)"
                )
            steps = np.arange(data.seq_len)[None, :] >= data.decoy_steps[:, None]
            self.step_weight = torch.as_tensor(steps.astype(np.float32), device=device)
        self.train_rows = data.subset("train")
        self.val_rows = data.subset("val")
        global_batch = config.train.batch_size * self.dist.world
        if len(self.train_rows) < global_batch:
            raise ConfigError(
                f"{len(self.train_rows)} training sequences are fewer than one "
                f"global batch ({config.train.batch_size} x {self.dist.world} "
                "ranks); collect more demonstrations or lower the batch size"
            )

    def _setup(self, config, data, out, device, dist, resume: bool, build) -> None:
        """What every family's trainer starts with: the seeded ``build()`` of its policy, the
        training set's normalisation in the policy's buffers (or ``RUN/last.pt`` restored on
        ``resume``), and the training set as tensors on ``device``."""
        self.config, self.data, self.out, self.device = config, data, out, device
        self.dist = dist or Distributed()
        torch.manual_seed(config.train.seed)
        self.policy = build().to(device)
        self.model = self.policy
        self.start_epoch, self.best_val, self.history = 0, math.inf, []
        self.last_future_loss = self.epoch_future_loss = 0.0
        self.last_reconstruction_loss = self.epoch_reconstruction_loss = 0.0
        self.last_grad_norm = 0.0
        self.epoch_grad_norms: list[float] = []
        self.norm = normalisation(data, config.train.std_floor)
        if resume:
            self._resume()
        else:
            for key, value in self.norm.items():
                getattr(self.policy, key).copy_(torch.as_tensor(value, dtype=torch.float32))
        self.frames = torch.as_tensor(data.frames, device=device)
        self.inputs = torch.as_tensor(data.inputs, device=device)
        self.targets = torch.as_tensor(data.targets, device=device)
        self.image_index = torch.as_tensor(data.image_index, device=device)

    # ----------------------------------------------------------------------------- resume
    def _resume(self) -> None:
        path = self.out / "last.pt"
        state = load_checkpoint(path, self.device)
        if state["config"] != self.config.to_dict():
            # Fields added since the checkpoint was written take their defaults.
            try:
                theirs = Config.from_dict(
                    {**state["config"], "family": state.get("family", DEFAULT_FAMILY)},
                    f"{path}: config",
                    type(self.config.model),
                    type(self.config.train),
                ).to_dict()
            except (ConfigError, TypeError) as exc:
                raise CheckpointError(str(exc)) from None
            ours = self.config.to_dict()
            diff = [
                f"{s}.{k}: checkpoint {theirs[s].get(k)!r} vs now {v!r}"
                for s in ("model", "train")
                for k, v in ours[s].items()
                if k not in ("epochs", "max_minutes", *SPEED_ONLY_TRAIN_FIELDS)
                and theirs.get(s, {}).get(k) != v
            ]
            if diff:
                raise CheckpointError(
                    f"{path}: does not match this run's configuration: " + "; ".join(diff[:4])
                )
        if state.get("dataset") != dataset_fingerprint(self.data):
            raise CheckpointError(
                f"{path}: was trained on different data (dataset fingerprint "
                f"{state.get('dataset')} vs {dataset_fingerprint(self.data)})"
            )
        if state["seq_len"] != self.data.seq_len:
            raise CheckpointError(
                f"{path}: sequence length {state['seq_len']} vs data {self.data.seq_len}"
            )
        self.policy.load_state_dict(state["model"])
        self.start_epoch = state["epoch"] + 1
        self.best_val = state.get("best_val", math.inf)
        self.history = state.get("history", [])
        self._resume_state = state

    # ---------------------------------------------------------------------------- batches
    def _batch(self, rows: np.ndarray, noise: torch.Tensor | None):
        rows_t = torch.as_tensor(rows, device=self.device)
        x = self.inputs[rows_t]
        if noise is not None:
            x = x + noise
        return x, self.image_index[rows_t], self.targets[rows_t]

    def _step_weight(self, rows: np.ndarray) -> torch.Tensor | None:
        """(B, T) loss weight of each step (skip_decoy_leg), or None: every step counts."""
        if self.step_weight is None:
            return None
        return self.step_weight[torch.as_tensor(rows, device=self.device)]

    def _predict(self, model, x: torch.Tensor, image_index: torch.Tensor, training=None):
        return model(
            x,
            frames=self.frames,
            image_index=image_index,
            bf16=self.config.train.encoder_bf16,
            training=training,
        )

    def frame_noise(self, epoch: int, step: int):
        """The step's pixel-noise function for Policy.forward (None when image noise is off):
        frame indices (N,) -> (N, 64, 64, 3) noise of variance ``image_noise_var``, each frame's
        drawn from its own generator seeded by (seed, epoch, step, frame), so it does not depend
        on the batch's order or the rank that encodes it."""
        var = self.config.train.image_noise_var
        if var <= 0:
            return None
        base = seeds.noise_seed(self.config.train.seed, epoch, step)
        std = math.sqrt(var)
        shape = tuple(self.frames.shape[1:])

        def noise(frame_ids: torch.Tensor) -> torch.Tensor:
            gen = torch.Generator()
            draws = []
            for f in frame_ids.tolist():
                gen.manual_seed(seeds.frame_noise_seed(base, f))
                draws.append(torch.randn(shape, generator=gen))
            return (torch.stack(draws) * std).to(self.device)

        return noise

    def augmentation(self, epoch: int, step: int, rows: np.ndarray):
        """The step's random windows ``(starts (B,), length)`` and image shifts ``(B, 2)`` for
        the whole global batch (None when off), drawn from (seed, epoch, step): every rank draws
        the same, and ``--resume`` repeats them."""
        cfg = self.config.train
        if not (cfg.clip_min_steps or cfg.image_shift_px):
            return None, None
        gen = seeds.stream(cfg.seed, epoch, step, 7)
        windows = shifts = None
        if cfg.clip_min_steps:
            length = int(
                gen.integers(min(cfg.clip_min_steps, self.data.seq_len), self.data.seq_len + 1)
            )
            starts = gen.integers(0, self.data.seq_len - length + 1, size=len(rows))
            windows = (starts, length)
        if cfg.image_shift_px:
            n = cfg.image_shift_px
            episodes = self.data.episode[rows]
            per_episode = {e: gen.integers(-n, n + 1, size=2) for e in np.unique(episodes)}
            shifts = np.stack([per_episode[e] for e in episodes]).astype(np.int64)
        return windows, shifts

    def epoch_order(self, epoch: int) -> np.ndarray:
        """The epoch's sequence order. With ``offsets_per_batch`` = k > 1, consecutive groups of
        k sequences come from one demonstration (different phase offsets), so a batch shows
        fewer distinct frames; k = 1 is a plain shuffle."""
        cfg = self.config.train
        gen = seeds.stream(cfg.seed, epoch)
        k = cfg.offsets_per_batch
        if k <= 1:
            return gen.permutation(self.train_rows)
        groups = []
        for e in np.unique(self.data.episode[self.train_rows]):
            rows = gen.permutation(self.train_rows[self.data.episode[self.train_rows] == e])
            groups += [rows[i : i + k] for i in range(0, len(rows), k)]
        return np.concatenate([groups[i] for i in gen.permutation(len(groups))])

    def steps_per_epoch(self) -> int:
        global_batch = self.config.train.batch_size * self.dist.world
        return max(1, len(self.train_rows) // global_batch)

    def train_step(self, epoch: int, step: int, order: np.ndarray | None = None) -> float:
        """One optimiser step on the epoch's ``step``-th global batch; returns the next-step
        loss averaged over every rank (= the loss of the whole global batch). With
        ``future_steps`` the optimised loss adds ``future_loss_weight`` x the future head's
        MSE, which is left in ``last_future_loss``."""
        cfg = self.config.train
        order = self.epoch_order(epoch) if order is None else order
        per_rank = cfg.batch_size
        global_batch = per_rank * self.dist.world
        rows = order[step * global_batch : (step + 1) * global_batch]
        noise_gen = torch.Generator().manual_seed(seeds.noise_seed(cfg.seed, epoch, step))
        noise = torch.randn((len(rows), self.data.seq_len, 24), generator=noise_gen)
        noise = noise * math.sqrt(cfg.input_noise_var)
        if cfg.input_noise_space == "normalised":  # the variance holds after normalisation
            noise = noise * self.policy.in_std.cpu()
        noise = noise.to(self.device)
        feature_noise = None
        if cfg.image_feature_noise_var > 0:  # drawn after the joint noise: that stays the same
            feature_noise = torch.randn(
                (len(rows), self.data.seq_len, IMAGE_FEATURES), generator=noise_gen
            )
            feature_noise = feature_noise * math.sqrt(cfg.image_feature_noise_var)
        mine = slice(self.dist.rank * per_rank, (self.dist.rank + 1) * per_rank)
        if feature_noise is not None:
            feature_noise = feature_noise[mine].to(self.device)
        self.model.train()
        x, image_index, y = self._batch(rows[mine], noise[mine])
        step_weight = self._step_weight(rows[mine])
        steps = self.config.model.future_steps
        y_future = future_targets(y, steps) if steps else None
        windows, shifts = self.augmentation(epoch, step, rows)
        if windows is not None:
            x, image_index, y, y_future, feature_noise, step_weight = clip_windows(
                x, image_index, y, windows[0][mine], windows[1], y_future, feature_noise,
                step_weight,
            )  # fmt: skip
        shift = None if shifts is None else torch.as_tensor(shifts[mine], device=self.device)
        inputs = TrainingInputs(shift, self.frame_noise(epoch, step), feature_noise)
        out = self._predict(self.model, x, image_index, inputs)
        loss = masked_mse(out.next_step, y, step_weight, cfg.command_loss)
        total = loss
        if out.future is not None:
            future_loss = masked_mse(out.future, y_future, step_weight, cfg.command_loss)
            total = total + cfg.future_loss_weight * future_loss
        if out.reconstruction_mse is not None:
            total = total + cfg.reconstruction_loss_weight * out.reconstruction_mse
        self.optimizer.zero_grad(set_to_none=True)
        total.backward()
        # After DDP's all-reduce, so every rank measures (and clips) the same gradient; with
        # clipping off the limit is infinite and the gradient is left as it was (x 1.0).
        limit = cfg.grad_clip_norm if cfg.grad_clip_norm > 0 else math.inf
        self.last_grad_norm = float(torch.nn.utils.clip_grad_norm_(self.model.parameters(), limit))
        self.optimizer.step()
        if out.future is not None:
            self.last_future_loss = self._mean_across_ranks(future_loss.detach())
        if out.reconstruction_mse is not None:
            self.last_reconstruction_loss = self._mean_across_ranks(out.reconstruction_mse.detach())
        return self._mean_across_ranks(loss.detach())

    def train_epoch(self, epoch: int) -> float:
        """The epoch's mean next-step loss (the future head's in ``epoch_future_loss``)."""
        order = self.epoch_order(epoch)
        steps = self.steps_per_epoch()
        total = future = reconstruction = 0.0
        norms = []
        for s in range(steps):
            total += self.train_step(epoch, s, order)
            future += self.last_future_loss
            reconstruction += self.last_reconstruction_loss
            norms.append(self.last_grad_norm)
        self.epoch_future_loss = future / steps
        self.epoch_reconstruction_loss = reconstruction / steps
        self.epoch_grad_norms = norms
        return total / steps

    def _mean_across_ranks(self, value: torch.Tensor) -> float:
        if self.dist.world > 1:
            import torch.distributed as dist

            value = value.clone()
            dist.all_reduce(value)
            value /= self.dist.world
        return float(value)

    @torch.no_grad()
    def validation_loss(self) -> float:
        rows = self.val_rows if self.val_rows.size else self.train_rows
        self.policy.eval()
        losses, weights = [], []
        for start in range(0, len(rows), 16):
            chunk = rows[start : start + 16]
            x, image_index, y = self._batch(chunk, None)
            step_weight = self._step_weight(chunk)
            pred = self._predict(self.policy, x, image_index)
            losses.append(float(masked_mse(pred, y, step_weight)))
            weights.append(len(chunk) if step_weight is None else float(step_weight.sum()))
        return float(np.average(losses, weights=weights))

    # ------------------------------------------------------------------------------- run
    def extra_state(self, epoch: int) -> dict:
        return {
            "seq_len": self.data.seq_len,
            "normalisation": {k: v.tolist() for k, v in self.norm.items()},
            "dataset": dataset_fingerprint(self.data),
            "files": self.data.files,
            "builder": self.data.config.__dict__,
            "best_val": self.best_val,
            "history": self.history,
            "epoch_finished": epoch,
        }

    def run(
        self, epochs: int | None = None, progress: bool = True, max_minutes=None, stop=None
    ) -> list[dict]:
        from tqdm import tqdm

        cfg = self.config.train
        epochs = cfg.epochs if epochs is None else epochs
        max_minutes = cfg.max_minutes if max_minutes is None else max_minutes
        # The wall budget covers the whole run: a resumed run has already spent its epochs'
        # time, so a killed and resumed training stops where an unbroken one would.
        spent_before = sum(r["seconds"] for r in self.history)
        start_time = time.perf_counter() - spent_before
        if max_minutes is not None and self.history and spent_before / 60.0 >= max_minutes:
            return self.history
        if self.history and self.dist.main:
            self._rewrite_log()
        bar = tqdm(
            range(self.start_epoch, epochs),
            initial=self.start_epoch,
            total=epochs,
            desc="train",
            unit="epoch",
            disable=not (progress and self.dist.main),
            dynamic_ncols=True,
        )
        for epoch in bar:
            t0 = time.perf_counter()
            train_loss = self.train_epoch(epoch)
            val_loss = self.validation_loss()
            row = {
                "epoch": epoch,
                "train_loss": train_loss,
                "val_loss": val_loss,
                "seconds": time.perf_counter() - t0,
                # The gradient's L2 norm over the epoch's steps, before any clipping: where a
                # loss spike starts and what a grad_clip_norm would cut.
                "grad_norm_median": float(np.median(self.epoch_grad_norms)),
                "grad_norm_max": float(np.max(self.epoch_grad_norms)),
            }
            if getattr(self.config.model, "future_steps", ()):
                row["train_future_loss"] = self.epoch_future_loss
            if getattr(self.config.model, "reconstruction_size", 0):
                row["train_reconstruction_loss"] = self.epoch_reconstruction_loss
            self.history.append(row)
            improved = val_loss < self.best_val
            if improved:
                self.best_val = val_loss
            out_of_time = (
                max_minutes is not None and (time.perf_counter() - start_time) / 60.0 >= max_minutes
            )
            # The run's final epoch is kept too (also when the wall budget ends it), so the
            # newest kept weights are always the end of a finished run (learning.average).
            final = epoch == epochs - 1 or out_of_time
            if self.dist.main:
                if improved:
                    self._save("best.pt", epoch, with_optimizer=False)
                if epoch == epochs - 1 or (epoch + 1) % cfg.checkpoint_every == 0:
                    self._save("last.pt", epoch)
                if cfg.keep_every and ((epoch + 1) % cfg.keep_every == 0 or final):
                    self._save(f"epoch_{epoch + 1:04d}.pt", epoch, with_optimizer=False)
                self._log(row)
            bar.set_postfix(
                train=f"{train_loss:.4g}", val=f"{val_loss:.4g}", best=f"{self.best_val:.4g}"
            )
            if out_of_time or (stop is not None and stop()):
                if self.dist.main:
                    self._save("last.pt", epoch)
                break
        if self.dist.main:
            plot_losses(self.history, self.out / "loss.png", self.config.train.command_loss)
            (self.out / "config.json").write_text(json.dumps(self.config.to_dict(), indent=1))
        return self.history

    def _save(self, name: str, epoch: int, with_optimizer: bool = True) -> None:
        """best.pt holds the weights; last.pt also the optimiser, for an exact --resume."""
        save_checkpoint(
            self.out / name,
            self.policy,
            self.optimizer if with_optimizer else None,
            self.config,
            epoch,
            self.extra_state(epoch),
        )

    def _rewrite_log(self) -> None:
        """log.csv from last.pt's history, so a resumed run's log matches its weights.

        A run killed between saving last.pt and appending its row, or a log.csv copied a
        moment after last.pt (a snapshot of a running training), would otherwise leave a
        missing or a repeated epoch in the log.
        """
        fields = list(dict.fromkeys(k for row in self.history for k in row))
        path = self.out / "log.csv"
        tmp = path.with_name(f".{path.name}.tmp")
        with tmp.open("w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=fields)
            writer.writeheader()
            writer.writerows(self.history)
        tmp.replace(path)

    def _log(self, row: dict) -> None:
        path = self.out / "log.csv"
        new = not path.exists() or row["epoch"] == 0
        with path.open("w" if new else "a", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=list(row))
            if new:
                writer.writeheader()
            writer.writerow(row)


def plot_losses(history: list[dict], path: Path, command_loss: str = "mse") -> None:
    if not history:
        return
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    epochs = [r["epoch"] for r in history]
    norms = all("grad_norm_max" in r for r in history)  # runs logged before it have none
    fig, axes = plt.subplots(
        2 if norms else 1, 1, figsize=(6, 6 if norms else 4), sharex=True, squeeze=False
    )
    ax = axes[0, 0]
    train = "train, L1" if command_loss == "l1" else "train"
    ax.semilogy(epochs, [r["train_loss"] for r in history], label=f"{train} (with input noise)")
    ax.semilogy(epochs, [r["val_loss"] for r in history], label="validation, MSE")
    ax.set_ylabel("loss (denormalised, joint 2 excluded)")
    ax.grid(True, alpha=0.3)
    ax.legend()
    if norms:  # a loss spike shows here first, as the largest step's gradient
        ax = axes[1, 0]
        ax.semilogy(epochs, [r["grad_norm_median"] for r in history], label="median")
        ax.semilogy(epochs, [r["grad_norm_max"] for r in history], label="largest", alpha=0.7)
        ax.set_ylabel("gradient norm per step")
        ax.grid(True, alpha=0.3)
        ax.legend()
    axes[-1, 0].set_xlabel("epoch")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
