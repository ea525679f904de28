"""The chunked transformer policy (family ``chunked``), in the style of ACT / Bi-ACT.

At every 50 Hz step the policy reads the follower's filtered (theta, omega, tau^res) (24) and
the 64x64 camera frame and predicts a *chunk* of the leader's next k commands (theta, omega,
tau^res at steps t+1 .. t+k; k = ``chunk`` = 20, 0.4 s). Overlapping chunks are blended by
temporal ensembling (ACT, Zhao et al. 2023): the command for step t is the weighted mean of
every chunk that covers t, weights w_i = exp(-m i) with i = 0 the *oldest* chunk (ACT's order
and its m = 0.01, ``ensemble_decay``), so a new chunk changes the command gradually.

Architecture (every size in :class:`ChunkedConfig`):

- image tokens through the project's own encoders (learning.models): CNN+MLP's three 4x4
  stride-2 convolutions to an 8x8 map whose 2x2 patches each become a token through a
  two-layer MLP (16 tokens); or CNN+spatial softmax's 16 keypoints, each (x, y) through a
  two-layer MLP (16 tokens);
- one state token: the normalised 24 features through a linear layer;
- learned position embeddings, a pre-norm transformer encoder over the 17 tokens, and a
  decoder whose k learned queries cross-attend to the encoder's output; a linear head gives
  each query's normalised 24 commands.

``image_entry`` is the paper's question transposed: ``tokens`` (default) puts the image tokens
into the encoder's sequence, so the image is attended at every layer; ``first`` fuses the
encoder's 32 image features (the LSTM's image input) into the state token only, before the
transformer, as the LSTM without each-layer input sees the image at its first layer only.

Not ACT's: no CVAE (ACT's style variable; with one operator's demonstrations there is one mode
per position, so it is left out), no ResNet (the paper's encoders), a single camera.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import ClassVar

import numpy as np
import torch
from torch import nn

from learning.config import ENCODERS, IMAGE_FEATURES, JOINT_FEATURES, Config, ConfigError
from learning.config import TrainConfig as _BaseTrainConfig

IMAGE_ENTRIES = ("tokens", "first")
#: Which of the follower's signals go in and which of the leader's come out (``signals``):
#: ``bilateral`` (theta, omega, tau^res in and out: the paper's), ``position`` (theta, omega
#: in and out: the follower then runs under position control), ``force-input`` (all three
#: in, theta and omega out: force seen but not commanded).
SIGNALS = ("bilateral", "position", "force-input")
FORCE = slice(16, 24)  # tau^res in the 24 features (controllers.hybrid.pack_response)
CHUNKED_PRESETS = ("cpu", "table", "wipe", "gpu", "smoke")


@dataclass(frozen=True)
class ChunkedConfig:
    """The chunked transformer's model (``[model]`` of a family-``chunked`` configuration)."""

    FAMILY: ClassVar[str] = "chunked"

    encoder: str = "mlp"
    #: "tokens": image tokens in the encoder's sequence (every layer); "first": the 32 image
    #: features fused into the state token before the encoder (module docstring).
    image_entry: str = "tokens"
    #: Future leader commands per prediction [50 Hz steps]: 20 = 0.4 s (ACT uses 100 at 50 Hz
    #: for slower tasks; this task's segments last 0.5-2 s).
    chunk: int = 20
    #: Temporal-ensembling coefficient m: weights exp(-m i), i = 0 the oldest chunk (ACT).
    #: 0 = the plain mean of the covering chunks; m < 0 weighs the newest chunk most, so a
    #: contact the policy sees reaches the command within fewer steps.
    ensemble_decay: float = 0.01
    d_model: int = 128
    heads: int = 4
    encoder_layers: int = 2
    decoder_layers: int = 1
    feedforward: int = 512
    #: An affine skip from the step's features to every chunk entry, per feature:
    #: ``gain * x_norm + bias``, fitted by least squares on the training set before training
    #: (the follower's theta and omega at t predict the leader's at t + j to a correlation of
    #: about 1, its tau^res the leader's with the opposite sign), so the transformer learns
    #: the chunk's departure from the present instead of the identity. False: ACT's plain head.
    residual: bool = False
    #: Dropout in the transformer layers. 0: the short CPU schedules here stop long before
    #: overfitting the 10 phase offsets; the input noise is the regulariser (paper, Training).
    dropout: float = 0.0
    mlp_channels: tuple[int, ...] = (16, 32, 32)  # CNN+MLP's three 4x4 stride-2 convolutions
    mlp_hidden: int = 512  # image_entry "first": the MLP to the 32 features
    ss_channels: tuple[int, ...] = (16, 16, 16, 16)  # spatial softmax's four 3x3 convolutions
    ss_temperature: float = 0.1
    #: SIGNALS: which follower signals go in, which leader signals come out.
    signals: str = "bilateral"

    @property
    def commands_force(self) -> bool:
        """Whether the policy's tau^res output commands the follower (bilateral control)."""
        return self.signals == "bilateral"

    def image_tokens(self) -> int:
        return 16 if self.image_entry == "tokens" else 0

    def validate(self) -> None:
        if self.encoder not in ENCODERS:
            raise ConfigError(f"[model] encoder must be one of {ENCODERS}, got {self.encoder!r}")
        if self.signals not in SIGNALS:
            raise ConfigError(f"[model] signals must be one of {SIGNALS}, got {self.signals!r}")
        if self.image_entry not in IMAGE_ENTRIES:
            raise ConfigError(
                f"[model] image_entry must be one of {IMAGE_ENTRIES}, got {self.image_entry!r}"
            )
        for name in ("chunk", "d_model", "heads", "encoder_layers", "decoder_layers"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ConfigError(f"[model] {name} must be a whole number >= 1, got {value!r}")
        if self.d_model % self.heads:
            raise ConfigError(
                f"[model] d_model ({self.d_model}) must be a multiple of heads ({self.heads})"
            )
        if not (math.isfinite(self.ensemble_decay) and abs(self.ensemble_decay) <= 10):
            raise ConfigError(
                f"[model] ensemble_decay must be a number in -10..10, got {self.ensemble_decay}"
            )
        if not 0 <= self.dropout < 1:
            raise ConfigError(f"[model] dropout must be in [0, 1), got {self.dropout}")
        if len(self.mlp_channels) != 3:
            raise ConfigError("[model] mlp_channels: the CNN+MLP encoder has 3 convolutions")
        if len(self.ss_channels) != 4 or self.ss_channels[-1] != IMAGE_FEATURES // 2:
            raise ConfigError("[model] ss_channels: 4 convolutions, the last with 16 channels")


#: TrainConfig fields the chunked trainer does not implement: they must keep their defaults.
_LSTM_ONLY = (
    "offsets_per_batch", "encoder_bf16", "encoder_bf16_emulated",
    "encoder_chunk_frames", "encoder_compile", "clip_min_steps", "image_shift_px",
    "image_noise_var", "image_feature_noise_var", "skip_decoy_leg",
)  # fmt: skip


@dataclass(frozen=True)
class ChunkedTrainConfig(_BaseTrainConfig):
    """Training of the chunked policy (``[train]``): AdamW with a cosine schedule over the
    run's optimiser steps, L1 on the normalised chunk (ACT's loss), batch-parallel windows.
    An epoch is ``samples_per_epoch`` independent (sequence, step) samples."""

    epochs: int = 10
    batch_size: int = 64
    lr: float = 3e-4
    command_loss: str = "l1"
    weight_decay: float = 1e-4
    #: "cosine" (to 0 at the last epoch's last step) or "constant".
    lr_schedule: str = "cosine"
    warmup_steps: int = 50
    #: Samples drawn per epoch (0: every valid (sequence, step) of the training set once).
    samples_per_epoch: int = 0
    #: Validation samples (a fixed draw from the validation sequences).
    val_samples: int = 2048
    #: The paper's variance 0.01 after normalisation: before it (``raw``, the lstm's default)
    #: its std of 0.1 exceeds the spread of several features, which a policy that sees one
    #: step cannot average away as the LSTM does (results/README.md: chunked: F, 75 % against 50 %).
    input_noise_space: str = "normalised"

    def validate(self) -> None:
        super().validate()
        base = _BaseTrainConfig()
        changed = [k for k in _LSTM_ONLY if getattr(self, k) != getattr(base, k)]
        if changed:
            raise ConfigError(
                f"[train] {', '.join(changed)}: settings of the lstm family's trainer, not "
                "used by the chunked family; remove them"
            )
        if self.lr_schedule not in ("cosine", "constant"):
            raise ConfigError(
                f"[train] lr_schedule: 'cosine' or 'constant', got {self.lr_schedule!r}"
            )
        if self.weight_decay < 0 or self.warmup_steps < 0:
            raise ConfigError("[train] weight_decay and warmup_steps must be >= 0")
        if self.samples_per_epoch < 0 or self.val_samples < 1:
            raise ConfigError("[train] samples_per_epoch must be >= 0 and val_samples >= 1")


def chunked_preset(name: str, encoder: str = "mlp", each_layer_input: bool = True) -> Config:
    """Sizes (BENCHMARKS.md: the chunked trainer, samples/s on 2 cores):

    - ``cpu``: the demo's, 10 epochs x 20,000 samples (about 2 min for CNN+MLP on 2 cores);
    - ``table``: Table I's scale, 20 epochs x 20,000 (about 4 min CNN+MLP, 8 min spatial
      softmax on 2 cores, the 10-minute goal's margin against the machine's +-40 %);
    - ``wipe``: the force task's recipe (results/wipe_contact, rounds 3 and 6): ``table``
      with every second epoch's weights kept (``keep_every = 2``, for the closed-loop choice
      ``bilateral-select --task wipe`` among epochs 12-20) and temporal ensembling at
      m = 0.1 (the blend of the covering chunks steadies the approach to the pad);
    - ``gpu``: wider and deeper, 40 epochs x 50,000 at batch 256;
    - ``smoke``: for tests.

    Channels of the image encoders are half the LSTM presets' (8, 16, 16): the transformer,
    not the convolutions, carries the model, and the narrower CNN is 1.3x the samples/s.
    ``each_layer_input`` False gives ``image_entry = "first"``."""
    entry = "tokens" if each_layer_input else "first"
    if name in ("cpu", "table", "wipe"):
        model = ChunkedConfig(mlp_channels=(8, 16, 16), ss_channels=(8, 8, 8, 16))
        epochs = 10 if name == "cpu" else 20
        train = ChunkedTrainConfig(epochs=epochs, batch_size=64, samples_per_epoch=20000)
        if name == "wipe":
            model = replace(model, ensemble_decay=0.1)
            train = replace(train, keep_every=2)
    elif name == "gpu":
        model = ChunkedConfig(d_model=256, encoder_layers=4, decoder_layers=2, feedforward=1024)
        train = ChunkedTrainConfig(epochs=40, batch_size=256, samples_per_epoch=50000)
    elif name == "smoke":
        model = ChunkedConfig(
            chunk=5, d_model=16, heads=2, encoder_layers=1, feedforward=32,
            mlp_channels=(4, 4, 8), mlp_hidden=32, ss_channels=(4, 4, 4, 16),
        )  # fmt: skip
        train = ChunkedTrainConfig(epochs=2, batch_size=8, samples_per_epoch=64, val_samples=64)
    else:
        raise ConfigError(
            f"unknown preset {name!r} for the chunked family; expected one of {CHUNKED_PRESETS}"
        )
    config = Config(replace(model, encoder=encoder, image_entry=entry), train)
    config.validate()
    return config


def ensembling_weights(n: int, decay: float) -> np.ndarray:
    """Temporal-ensembling weights of ``n`` chunks covering one step, oldest first:
    exp(-decay i) normalised to sum 1 (ACT's order: with decay > 0 the oldest chunk weighs
    most, with decay < 0 the newest)."""
    i = np.arange(n)
    w = np.exp(-decay * (i - (n - 1 if decay < 0 else 0)))  # largest weight 1: no overflow
    return w / w.sum()


class ChunkedTransformer(nn.Module):
    """The policy module (see module docstring); normalisation in buffers, as the LSTM's."""

    def __init__(self, cfg: ChunkedConfig) -> None:
        from learning.models import CNNMLPEncoder, SpatialSoftmaxEncoder

        super().__init__()
        cfg.validate()
        self.cfg = cfg
        d, tokens = cfg.d_model, cfg.image_entry == "tokens"
        if cfg.encoder == "mlp":
            self.image_encoder = CNNMLPEncoder(cfg.mlp_channels, cfg.mlp_hidden, head=not tokens)
            token_in = 4 * cfg.mlp_channels[-1]  # a 2x2 patch of the 8x8 map
        else:
            self.image_encoder = SpatialSoftmaxEncoder(cfg.ss_channels, cfg.ss_temperature)
            token_in = 2  # one keypoint's (x, y)
        if tokens:
            self.image_token = nn.Sequential(nn.Linear(token_in, d), nn.ReLU(), nn.Linear(d, d))
            self.state_token = nn.Linear(JOINT_FEATURES, d)
        else:
            self.image_token = None
            self.state_token = nn.Linear(JOINT_FEATURES + IMAGE_FEATURES, d)
        self.position = nn.Parameter(torch.randn(1, 1 + cfg.image_tokens(), d) * 0.02)
        self.queries = nn.Parameter(torch.randn(cfg.chunk, d) * 0.02)

        def layer(kind):
            return kind(
                d, cfg.heads, cfg.feedforward, cfg.dropout, batch_first=True, norm_first=True
            )

        self.encoder = nn.TransformerEncoder(
            layer(nn.TransformerEncoderLayer), cfg.encoder_layers, enable_nested_tensor=False
        )
        self.decoder = nn.TransformerDecoder(layer(nn.TransformerDecoderLayer), cfg.decoder_layers)
        self.norm = nn.LayerNorm(d)
        self.head = nn.Linear(d, JOINT_FEATURES)
        for name in ("in_mean", "in_std", "out_mean", "out_std"):
            init = torch.zeros if "mean" in name else torch.ones
            self.register_buffer(name, init(JOINT_FEATURES))
        # ``signals``: features kept on the way in and out (1) or zeroed (0); from the config,
        # not stored (older checkpoints are "bilateral": all kept).
        keep_in, keep_out = torch.ones(JOINT_FEATURES), torch.ones(JOINT_FEATURES)
        if cfg.signals == "position":
            keep_in[FORCE] = 0.0
        if not cfg.commands_force:
            keep_out[FORCE] = 0.0
        self.register_buffer("keep_in", keep_in, persistent=False)
        self.register_buffer("keep_out", keep_out, persistent=False)
        #: ``residual``: the fitted skip (normalised input -> normalised output), zero if off.
        self.register_buffer("skip_gain", torch.zeros(JOINT_FEATURES))
        self.register_buffer("skip_bias", torch.zeros(JOINT_FEATURES))

    def _load_from_state_dict(self, state_dict, prefix, *args, **kwargs):
        # Checkpoints written before ``residual`` existed hold no skip: it is zero (off).
        if not self.cfg.residual:
            for name in ("skip_gain", "skip_bias"):
                state_dict.setdefault(prefix + name, torch.zeros(JOINT_FEATURES))
        super()._load_from_state_dict(state_dict, prefix, *args, **kwargs)

    def image_input(self, images: torch.Tensor) -> torch.Tensor:
        """(N, 64, 64, 3) uint8 -> (N, 16, d_model) image tokens (``tokens``) or the (N, 32)
        image features (``first``)."""
        x = images.permute(0, 3, 1, 2).float() / 255.0
        enc = self.image_encoder
        if self.image_token is None:
            return enc(x)
        if self.cfg.encoder == "mlp":
            maps = enc.conv(x)  # (N, C, 8, 8)
            n, c = maps.shape[:2]
            patches = maps.reshape(n, c, 4, 2, 4, 2).permute(0, 2, 4, 1, 3, 5).reshape(n, 16, 4 * c)
        else:
            keypoints = enc(x)  # (N, 32): x_0..x_15, y_0..y_15
            patches = torch.stack([keypoints[:, :16], keypoints[:, 16:]], dim=-1)
        return self.image_token(patches)

    def forward_normalised(self, x_norm: torch.Tensor, image_in: torch.Tensor) -> torch.Tensor:
        """Normalised features (B, 24) and :meth:`image_input`'s rows (B, ...) -> the normalised
        chunk (B, k, 24)."""
        if self.image_token is None:
            tokens = self.state_token(torch.cat([x_norm, image_in], dim=-1))[:, None]
        else:
            tokens = torch.cat([self.state_token(x_norm)[:, None], image_in], dim=1)
        memory = self.encoder(tokens + self.position)
        queries = self.queries.expand(x_norm.shape[0], -1, -1)
        chunk = self.head(self.norm(self.decoder(queries, memory)))
        if self.cfg.residual:
            chunk = chunk + (self.skip_gain * x_norm + self.skip_bias)[:, None]
        return chunk * self.keep_out

    def normalise(self, joints_raw: torch.Tensor) -> torch.Tensor:
        """Normalised features; the signals the policy does not take (``signals``) are 0."""
        return (joints_raw - self.in_mean) / self.in_std * self.keep_in

    def normalise_target(self, chunk_raw: torch.Tensor) -> torch.Tensor:
        """The training target, normalised; the signals the policy does not output are 0."""
        return (chunk_raw - self.out_mean) / self.out_std * self.keep_out

    def denormalise(self, chunk_norm: torch.Tensor) -> torch.Tensor:
        """Denormalised chunk; a signal the policy does not output is 0 (no force command)."""
        return (chunk_norm * self.out_std + self.out_mean) * self.keep_out

    @torch.no_grad()
    def predict_chunk(self, joints_raw: torch.Tensor, images: torch.Tensor) -> torch.Tensor:
        """Raw features (B, 24) and (B, 64, 64, 3) uint8 frames -> the denormalised chunk
        (B, k, 24): the leader's (theta, omega, tau^res) at steps t+1 .. t+k [rad, rad/s, Nm]."""
        return self.denormalise(
            self.forward_normalised(self.normalise(joints_raw), self.image_input(images))
        )


class ChunkStepper:
    """Temporal ensembling at run time (family ``chunked``): one chunk per 50 Hz step, the
    command the weighted mean of the chunks that cover the step. Several members (an
    ensemble file) predict the mean of their chunks."""

    def __init__(self, members: list[ChunkedTransformer]) -> None:
        self.members = list(members)
        self.chunk = members[0].cfg.chunk
        self.decay = members[0].cfg.ensemble_decay
        for m in self.members[1:]:
            if (m.cfg.chunk, m.cfg.ensemble_decay) != (self.chunk, self.decay):
                raise ValueError("ensemble members must agree on chunk and ensemble_decay")
        self.reset()

    def reset(self) -> None:
        self.step = 0
        #: (step predicted at, denormalised chunk (k, 24)) of the chunks still covering a step.
        self.history: list[tuple[int, np.ndarray]] = []
        self.last_chunk: np.ndarray | None = None

    def act(self, features: np.ndarray, frame: np.ndarray) -> np.ndarray:
        x = torch.as_tensor(features, dtype=torch.float32)[None]
        image = torch.as_tensor(frame)[None]
        chunks = [m.predict_chunk(x, image)[0] for m in self.members]
        chunk = (torch.stack(chunks).mean(0) if len(chunks) > 1 else chunks[0]).numpy()
        self.last_chunk = chunk.astype(float)
        t = self.step
        self.history = [(s, c) for s, c in self.history if t - s < self.chunk]
        self.history.append((t, self.last_chunk))
        covering = np.stack([c[t - s] for s, c in self.history])  # oldest first
        self.step += 1
        return ensembling_weights(len(covering), self.decay) @ covering


def chunked_label(model: ChunkedConfig) -> dict:
    encoder = "CNN + MLP" if model.encoder == "mlp" else "CNN + spatial softmax"
    return {
        "encoder": f"chunked transformer, {encoder}",
        "each_layer_input": "w/" if model.image_entry == "tokens" else "w/o",
    }


def chunked_stepper(members: list, state: dict, image_lowpass_hz: float = 0.0) -> ChunkStepper:
    if image_lowpass_hz:
        raise ValueError(
            "image_lowpass_hz: the run-time image-feature filter is for the lstm family only "
            "(the chunked family's image tokens are not the 32 features it filters)"
        )
    return ChunkStepper(members)
