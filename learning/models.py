"""The paper's networks (Method): two image encoders and the each-layer-input LSTM.

- :class:`CNNMLPEncoder`: 64x64x3 -> three 4x4 stride-2 convolutions (64 -> 32 -> 16 -> 8) ->
  fully connected 1024 -> 32, ReLU between layers.
- :class:`SpatialSoftmaxEncoder`: four 3x3 stride-1 convolutions at full resolution, then a
  spatial softmax over each of the 16 last channels with a learnable temperature; the expected
  image coordinates in [-1, 1], ordered [x_0..x_15, y_0..y_15] (32 features).
- :class:`EachLayerLSTM`: stacked single-layer LSTMs; layer k reads the previous layer's output,
  concatenated with the image features z when ``mask[k]``; the output layer (24) likewise.
  Training runs each layer as one fused ``nn.LSTM`` call over the whole sequence;
  :meth:`Policy.step` runs one time step with the same weights (addmm on concatenated weights).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch
from torch import nn
from torch.utils.checkpoint import checkpoint

from learning.config import IMAGE_FEATURES, JOINT_FEATURES, ModelConfig


def _stack_step_eager(
    x: torch.Tensor,
    z: torch.Tensor,
    hs: list[torch.Tensor],
    cs: list[torch.Tensor],
    weights: list[torch.Tensor],
    biases: list[torch.Tensor],
    mask: list[bool],
) -> tuple[torch.Tensor, list[torch.Tensor], list[torch.Tensor]]:
    """One time step through the stacked LSTM: per layer one addmm on [x, (z,) h] with the
    concatenated [W_ih | W_hh]^T, then the gate nonlinearities (PyTorch's gate order i, f, g,
    o). Compiled with TorchScript so the per-op Python overhead of the 6-layer loop goes away."""
    new_h: list[torch.Tensor] = []
    new_c: list[torch.Tensor] = []
    for k in range(len(weights)):
        if mask[k]:
            inp = torch.cat([x, z, hs[k]], dim=1)
        else:
            inp = torch.cat([x, hs[k]], dim=1)
        i, f, g, o = torch.addmm(biases[k], inp, weights[k]).chunk(4, 1)
        c = torch.sigmoid(f) * cs[k] + torch.sigmoid(i) * torch.tanh(g)
        h = torch.sigmoid(o) * torch.tanh(c)
        new_h.append(h)
        new_c.append(c)
        x = h
    return x, new_h, new_c


def _compile_stack_step():
    """TorchScript saves ~25 % of the step on a CPU (BENCHMARKS.md). PyTorch marks
    torch.jit.script deprecated; when it is gone the eager function (same code) is used."""
    import warnings

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            return torch.jit.script(_stack_step_eager)
    except Exception:  # pragma: no cover - depends on the installed PyTorch
        return _stack_step_eager


_stack_step = _compile_stack_step()


def gather_rows(table: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
    """``table[index]`` for an (N, F) table and an integer index of any shape -> (*index, F),
    with a deterministic backward pass. Advanced indexing's backward (index_put_ with
    accumulation) adds with atomics on a CPU, so a training's gradients, and so its weights,
    differed between two runs on one machine; index_select's backward (index_add_) does not."""
    return table.index_select(0, index.reshape(-1)).reshape(*index.shape, table.shape[-1])


def shift_images(images: torch.Tensor, dy: int, dx: int) -> torch.Tensor:
    """(N, H, W, C) images moved down by ``dy`` and right by ``dx`` pixels (negative: up, left),
    the uncovered border filled by replicating the edge pixels (pad-and-crop)."""
    h, w = images.shape[-3], images.shape[-2]
    rows = (torch.arange(h, device=images.device) - dy).clamp(0, h - 1)
    cols = (torch.arange(w, device=images.device) - dx).clamp(0, w - 1)
    return images[:, rows][:, :, cols]


def _float32(t: torch.Tensor):
    """A context in which autocast is off (float32 math inside a bf16-autocast encoder)."""
    return torch.autocast(t.device.type, enabled=False)


def round_to_bf16(t: torch.Tensor) -> torch.Tensor:
    """``t`` rounded to the nearest bfloat16 and kept in its own dtype. The casts are
    differentiable, so the gradient flowing back through this point is rounded too."""
    return t.to(torch.bfloat16).to(t.dtype)


def _conv_layers(layers: nn.Sequential, x: torch.Tensor, rounded: bool) -> torch.Tensor:
    """``layers`` (Conv2d and elementwise modules) applied to ``x``. ``rounded``: each
    convolution's input, weight, bias and output rounded to bfloat16 (so their gradients
    too), as bfloat16 autocast has them, while the arithmetic stays float32 (training option
    ``encoder_bf16_emulated``). Only the first input is rounded here: the elementwise modules
    between convolutions (ReLU) keep bfloat16 values exact, so every later input already is,
    and the gradient reaching it is rounded at the preceding output."""
    if not rounded:
        return layers(x)
    r = round_to_bf16
    x = r(x)
    for layer in layers:
        if isinstance(layer, nn.Conv2d):
            x = r(layer._conv_forward(x, r(layer.weight), r(layer.bias)))
        else:
            x = layer(x)
    return x


class CNNMLPEncoder(nn.Module):
    def __init__(self, channels=(32, 64, 128), hidden: int = 1024, head: bool = True) -> None:
        """``head`` False: the convolutions only, for a policy that reads the (C, 8, 8) map
        itself (learning.chunked's image tokens); ``forward`` then needs the head."""
        super().__init__()
        layers, c_in = [], 3
        for c in channels:  # 4x4, stride 2, padding 1: each halves the image
            layers += [nn.Conv2d(c_in, c, kernel_size=4, stride=2, padding=1), nn.ReLU()]
            c_in = c
        self.conv = nn.Sequential(*layers)
        self.round_bf16 = False  # Policy.set_training_encoder; a plain attribute, not state
        self.mlp = None
        if head:
            self.mlp = nn.Sequential(
                nn.Flatten(),
                nn.Linear(c_in * 8 * 8, hidden),
                nn.ReLU(),
                nn.Linear(hidden, IMAGE_FEATURES),
            )

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        maps = _conv_layers(self.conv, image, self.round_bf16)
        with _float32(maps):  # under bf16 autocast only the convolutions run in bf16
            return self.mlp(maps.float())


class SpatialSoftmaxEncoder(nn.Module):
    def __init__(self, channels=(32, 32, 32, 16), temperature: float = 0.1) -> None:
        super().__init__()
        layers, c_in = [], 3
        for k, c in enumerate(channels):  # 3x3, stride 1, padding 1: no downsampling
            layers.append(nn.Conv2d(c_in, c, kernel_size=3, stride=1, padding=1))
            if k < len(channels) - 1:
                layers.append(nn.ReLU())
            c_in = c
        self.conv = nn.Sequential(*layers)
        self.round_bf16 = False  # Policy.set_training_encoder; a plain attribute, not state
        self.log_temperature = nn.Parameter(torch.tensor(float(temperature)).log())
        # The 64x64 grid as buffers (not saved: the state dict is unchanged), so the encoder
        # has no state that changes between calls (torch.compile and recomputation see the
        # same graph every time); other sizes are computed per call.
        gx, gy = self._grid(64, 64, None)
        self.register_buffer("grid_x", gx, persistent=False)
        self.register_buffer("grid_y", gy, persistent=False)

    @staticmethod
    def _grid(h: int, w: int, device) -> tuple[torch.Tensor, torch.Tensor]:
        xs = torch.linspace(-1.0, 1.0, w, device=device)
        ys = torch.linspace(-1.0, 1.0, h, device=device)
        gy, gx = torch.meshgrid(ys, xs, indexing="ij")
        return gx.reshape(-1), gy.reshape(-1)

    def _coordinates(self, h: int, w: int) -> tuple[torch.Tensor, torch.Tensor]:
        if (h, w) == (64, 64):
            return self.grid_x, self.grid_y
        return self._grid(h, w, self.grid_x.device)

    def keypoint_maps(self, image: torch.Tensor) -> torch.Tensor:
        """(B, 3, H, W) -> (B, 16, H, W) last-layer maps, already divided by the temperature.

        conv(x) / T = conv_{W/T, b/T}(x): dividing the last layer's 16 x C x 3 x 3 weights
        instead of the (B, 16, 64, 64) maps is the same function and gradient, without two
        full-resolution elementwise passes forward and three backward (a third of the encoder's
        training time on a CPU; BENCHMARKS.md)."""
        last = self.conv[-1]
        inv_t = torch.exp(-self.log_temperature)
        x = _conv_layers(self.conv[:-1], image, self.round_bf16)
        weight, bias = last.weight * inv_t, last.bias * inv_t
        if not self.round_bf16:
            return nn.functional.conv2d(x, weight, bias, padding=1)
        r = round_to_bf16  # x is rounded already (_conv_layers)
        return r(nn.functional.conv2d(x, r(weight), r(bias), padding=1))

    def spatial_softmax(self, maps: torch.Tensor) -> torch.Tensor:
        """(B, 16, H, W) maps -> (B, 32) expected coordinates [x_0..x_15, y_0..y_15]."""
        b, c, h, w = maps.shape
        with _float32(maps):  # the softmax and the expected coordinates stay float32
            attention = torch.softmax(maps.float().reshape(b, c, h * w), dim=-1)
            gx, gy = self._coordinates(h, w)
            x = attention @ gx  # (B, 16) expected x of each keypoint
            y = attention @ gy
        return torch.cat([x, y], dim=-1)

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        return self.spatial_softmax(self.keypoint_maps(image))


def make_encoder(cfg: ModelConfig) -> nn.Module:
    if cfg.encoder == "mlp":
        return CNNMLPEncoder(cfg.mlp_channels, cfg.mlp_hidden)
    return SpatialSoftmaxEncoder(cfg.ss_channels, cfg.ss_temperature)


class EachLayerLSTM(nn.Module):
    """Stacked LSTM with the image features concatenated to the inputs of the masked layers.

    ``future_heads`` > 0 adds a linear head beside the output layer, on the same input, that
    predicts the leader's features that many horizons ahead (ModelConfig.future_steps): a
    training signal only; the policy's output is the output layer's alone."""

    def __init__(
        self, layers: int, hidden: int, mask: tuple[bool, ...], future_heads: int = 0
    ) -> None:
        super().__init__()
        self.mask = tuple(mask)
        self.hidden = hidden
        sizes = [JOINT_FEATURES] + [hidden] * layers
        self.layers = nn.ModuleList(
            nn.LSTM(sizes[k] + (IMAGE_FEATURES if self.mask[k] else 0), hidden, batch_first=True)
            for k in range(layers)
        )
        top = hidden + (IMAGE_FEATURES if self.mask[-1] else 0)
        self.output = nn.Linear(top, JOINT_FEATURES)
        # Absent (not a zero-sized layer) without horizons: older checkpoints load unchanged.
        self.future = nn.Linear(top, JOINT_FEATURES * future_heads) if future_heads else None

    def forward(
        self, joints: torch.Tensor, features: torch.Tensor, state=None, return_top: bool = False
    ):
        """joints (B, T, 24), features (B, T, 32) -> outputs (B, T, 24) and the final state
        (and, with ``return_top``, the output layer's input, for the future head).

        ``features`` may also be a list with one tensor per layer (L LSTM layers + output), so a
        test can tell through which layer a gradient arrives."""
        per_input = (
            features if isinstance(features, (list, tuple)) else [features] * (len(self.layers) + 1)
        )
        x = joints
        new_state = []
        for k, lstm in enumerate(self.layers):
            inp = torch.cat([x, per_input[k]], dim=-1) if self.mask[k] else x
            hc = None if state is None else state[k]
            x, (h, c) = lstm(inp, hc)  # one fused call over the whole sequence
            new_state.append((h, c))
        out_in = torch.cat([x, per_input[-1]], dim=-1) if self.mask[-1] else x
        out = self.output(out_in)
        return (out, new_state, out_in) if return_top else (out, new_state)


@dataclass(frozen=True)
class TrainingInputs:
    """The training-time inputs of one batch over a frame store (``Policy.forward(training=)``).

    - ``image_shift`` (B, 2) integer (dy, dx): moves every frame of sequence b
      (augmentation, :func:`shift_images`); each distinct (frame, shift) is encoded once.
    - ``frame_noise``: a function from the (N,) frame indices about to be encoded to
      (N, 64, 64, 3) float pixel noise (intensities in [0, 1]), so each frame's noise depends
      on the frame, not on where in the batch it sits.
    - ``feature_noise`` (B, T, 32): added to the image features before the LSTM.
    """

    image_shift: torch.Tensor | None = None
    frame_noise: Callable[[torch.Tensor], torch.Tensor] | None = None
    feature_noise: torch.Tensor | None = None


@dataclass(frozen=True)
class TrainingOutput:
    """What ``Policy.forward(training=)`` returns; every prediction denormalised (raw units).

    - ``next_step`` (B, T, 24): the leader's next features, as ``forward`` without training.
    - ``future`` (B, T, H, 24) or None (no ``future_steps``): the leader's features
      ``future_steps[j]`` steps after step t, at [:, t, j].
    - ``reconstruction_mse`` (scalar) or None (no ``reconstruction_size``): the decoder's MSE
      over the distinct frames encoded (:meth:`Policy.reconstruction_mse`).
    """

    next_step: torch.Tensor
    future: torch.Tensor | None = None
    reconstruction_mse: torch.Tensor | None = None


class Policy(nn.Module):
    """Encoder + each-layer-input LSTM, with input/output normalisation stored as buffers."""

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        cfg.validate()
        self.cfg = cfg
        self.encoder = make_encoder(cfg)
        self.lstm = EachLayerLSTM(
            cfg.lstm_layers, cfg.lstm_hidden, cfg.mask(), len(cfg.future_steps)
        )
        # Training only, as the spatial autoencoder of Finn et al. 2016 (the paper's spatial
        # softmax reference): a linear map from the 32 features to a downsampled image. Absent
        # when off, so older checkpoints load unchanged.
        size = cfg.reconstruction_size
        self.decoder = nn.Linear(IMAGE_FEATURES, 3 * size * size) if size else None
        self.set_training_encoder()
        for name in ("in_mean", "in_std", "out_mean", "out_std"):
            self.register_buffer(
                name, torch.zeros(JOINT_FEATURES) if "mean" in name else torch.ones(JOINT_FEATURES)
            )
        self._fused: list[tuple[torch.Tensor, torch.Tensor]] | None = None

    # ------------------------------------------------------------------------ training path
    def set_training_encoder(
        self, chunk_frames: int = 0, compile: bool = False, round_bf16: bool = False
    ) -> None:
        """Training settings of :meth:`encode`. ``chunk_frames`` and ``compile`` (training
        options ``encoder_chunk_frames`` and ``encoder_compile``) are speed settings: neither
        changes the function or its gradients. ``round_bf16`` (``encoder_bf16_emulated``) does:
        it rounds each convolution's input, weight, bias and output, and so their gradients,
        to bfloat16 in float32 arithmetic, the numerics of ``encoder_bf16`` on a CPU that has
        no native bfloat16, where the real autocast is several times slower.

        ``chunk_frames`` > 0 encodes the frames in chunks of that many and, when gradients are
        on, recomputes each chunk's activations in the backward pass (activation checkpointing)
        instead of keeping the whole batch's. A chunk's full-resolution maps then stay in the
        CPU's cache between its forward and backward pass: the spatial softmax's 922-frame
        batch of (8, 64, 64) maps is 60 MB per layer, a 32-frame chunk 2 MB (BENCHMARKS.md:
        trainer). The last chunk is padded with repeated frames, so every chunk has the same
        shape. ``compile`` runs the encoder through ``torch.compile`` (fused elementwise
        passes around the convolutions; needs a C++ compiler on a CPU)."""
        if chunk_frames < 0:
            raise ValueError(f"chunk_frames must be >= 0, got {chunk_frames}")
        self._chunk_frames = int(chunk_frames)
        self.encoder.round_bf16 = bool(round_bf16)
        # Inductor otherwise fuses a rounding cast pair away (float32 -> bf16 -> float32 kept in
        # registers as float32), and the compiled encoder would not round at all.
        options = {"emulate_precision_casts": True} if round_bf16 else None
        # A plain attribute, not a submodule: the state dict keeps only ``encoder.*``.
        self._compiled_encoder = (
            torch.compile(self.encoder.forward, dynamic=False, options=options) if compile else None
        )

    def _encode_frames(
        self, frames: torch.Tensor, bf16: bool, noise: torch.Tensor | None = None
    ) -> torch.Tensor:
        # The permuted view of NHWC frames is channels-last in memory, the layout oneDNN's
        # convolutions prefer on a CPU.
        x = frames.permute(0, 3, 1, 2).float() / 255.0
        if noise is not None:  # training-time pixel noise, intensities in [0, 1]
            x = x + noise.permute(0, 3, 1, 2)
        with torch.autocast(x.device.type, dtype=torch.bfloat16, enabled=bf16):
            z = (self._compiled_encoder or self.encoder)(x)
        return z.float()

    def encode(
        self, images: torch.Tensor, bf16: bool = False, noise: torch.Tensor | None = None
    ) -> torch.Tensor:
        """(..., 64, 64, 3) uint8 -> (..., 32) float32 features. ``bf16`` runs the encoder under
        bfloat16 autocast (training option ``encoder_bf16``; inference stays float32); see
        :meth:`set_training_encoder` for the chunked, recomputed training path. ``noise``
        (float, the images' shape) is added to the pixel intensities, scaled to [0, 1], before
        the encoder (training option ``image_noise_var``)."""
        lead = images.shape[:-3]
        flat = images.reshape(-1, *images.shape[-3:])
        flat_noise = None if noise is None else noise.reshape(flat.shape)
        n, chunk = flat.shape[0], self._chunk_frames
        if chunk <= 0:
            z = self._encode_frames(flat, bf16, flat_noise)
        else:
            pad = (-n) % chunk
            if pad:
                flat = torch.cat([flat, flat[:1].expand(pad, *flat.shape[1:])])
                if flat_noise is not None:
                    flat_noise = torch.cat(
                        [flat_noise, flat_noise[:1].expand(pad, *flat_noise.shape[1:])]
                    )
            parts = []
            for start in range(0, n + pad, chunk):
                part = flat[start : start + chunk]
                part_noise = None if flat_noise is None else flat_noise[start : start + chunk]
                if torch.is_grad_enabled():
                    parts.append(
                        checkpoint(
                            self._encode_frames,
                            part,
                            bf16,
                            part_noise,
                            use_reentrant=False,
                            # The encoders draw no random numbers (the noise comes in drawn).
                            preserve_rng_state=False,
                        )
                    )
                else:
                    parts.append(self._encode_frames(part, bf16, part_noise))
            z = torch.cat(parts)[:n]
        return z.reshape(*lead, IMAGE_FEATURES)

    def forward(
        self,
        joints_raw: torch.Tensor,
        images: torch.Tensor | None = None,
        features: torch.Tensor | None = None,
        frames: torch.Tensor | None = None,
        image_index: torch.Tensor | None = None,
        bf16: bool = False,
        training: TrainingInputs | None = None,
    ) -> torch.Tensor | TrainingOutput:
        """Raw follower features (B, T, 24) and the images -> denormalised prediction of the
        leader's next features (B, T, 24). The images come as frames (B, T, 64, 64, 3), as
        precomputed features (B, T, 32), or as a frame store ``frames`` (F, 64, 64, 3) with
        ``image_index`` (B, T): then each distinct frame is encoded once, however many
        sequences show it (the 10 phase offsets of a demonstration share their frames).
        With ``image_frames = "first"`` every step sees the sequence's first image.

        ``training`` (a frame store only) applies the batch's training-time inputs
        (:class:`TrainingInputs`) and returns a :class:`TrainingOutput`: the next-step
        prediction, plus the future head's predictions when the model has ``future_steps`` and
        the decoder's reconstruction MSE when it has ``reconstruction_size``. It is an argument
        of ``forward``, not a method of its own, so that DistributedDataParallel sees the call."""
        if self.cfg.image_frames == "first":
            if features is not None:
                features = features[:, :1].expand_as(features)
            elif frames is not None:
                image_index = image_index[:, :1].expand_as(image_index)
            else:
                images = images[:, :1].expand_as(images)
        if training is not None and frames is None:
            raise ValueError("training inputs need the frame store (frames, image_index)")
        extras = training or TrainingInputs()
        reconstruction = None
        if features is not None:
            z = features
        elif frames is not None:
            if extras.image_shift is not None:
                images, frame_ids, inverse = self._shifted_frames(
                    frames, image_index, extras.image_shift
                )
            else:
                frame_ids, inverse = torch.unique(image_index, return_inverse=True)
                images = frames[frame_ids]
            noise = None if extras.frame_noise is None else extras.frame_noise(frame_ids)
            z_unique = self.encode(images, bf16, noise)
            z = gather_rows(z_unique, inverse)
            if training is not None and self.decoder is not None:
                reconstruction = self.reconstruction_mse(z_unique, images)
        else:
            z = self.encode(images, bf16)
        if extras.feature_noise is not None:
            z = z + extras.feature_noise
        x = (joints_raw - self.in_mean) / self.in_std
        if training is None or self.lstm.future is None:
            y, _ = self.lstm(x, z)
            out = y * self.out_std + self.out_mean
            return out if training is None else TrainingOutput(out, None, reconstruction)
        y, _, out_in = self.lstm(x, z, return_top=True)
        future = self.lstm.future(out_in).unflatten(-1, (-1, JOINT_FEATURES))
        return TrainingOutput(
            y * self.out_std + self.out_mean,
            future * self.out_std + self.out_mean,
            reconstruction,
        )

    def reconstruction_mse(self, z: torch.Tensor, images: torch.Tensor) -> torch.Tensor:
        """MSE of the decoder's image from the features z (N, 32) against the (N, 64, 64, 3)
        uint8 images, average-pooled to ``reconstruction_size`` squared, intensities in [0, 1]
        (the clean image: pixel noise is not reconstructed)."""
        if self.decoder is None:
            raise ValueError("reconstruction_mse needs a model with reconstruction_size > 0")
        size = self.cfg.reconstruction_size
        target = images.permute(0, 3, 1, 2).float() / 255.0
        target = nn.functional.adaptive_avg_pool2d(target, size)
        pred = self.decoder(z.float()).reshape(-1, 3, size, size)
        return torch.mean((pred - target) ** 2)

    def _shifted_frames(self, frames, image_index, image_shift):
        """The distinct (frame, shift) pairs of a batch: their shifted images (N, 64, 64, 3),
        frame indices (N,) and the (B, T) index of each step's pair."""
        span = 129  # shift codes for |dy|, |dx| <= 64
        code = (image_shift[:, 0] + 64) * span + (image_shift[:, 1] + 64)
        key = image_index * span * span + code.to(image_index.device)[:, None]
        unique, inverse = torch.unique(key, return_inverse=True)
        frame_ids = unique // (span * span)
        images = frames[frame_ids]
        shift = unique % (span * span)
        dy, dx = shift // span - 64, shift % span - 64
        shifted = torch.empty_like(images)
        for a, b in torch.unique(torch.stack([dy, dx], 1), dim=0).tolist():
            sel = (dy == a) & (dx == b)
            shifted[sel] = shift_images(images[sel], a, b)
        return shifted, frame_ids, inverse

    # ----------------------------------------------------------------------- inference path
    def fuse(self) -> None:
        """Concatenate each layer's weights for :meth:`step` (call after loading weights)."""
        weights, biases = [], []
        for lstm in self.lstm.layers:
            w = torch.cat([lstm.weight_ih_l0, lstm.weight_hh_l0], dim=1).detach().t().contiguous()
            weights.append(w)
            biases.append((lstm.bias_ih_l0 + lstm.bias_hh_l0).detach())
        self._fused = (weights, biases)

    def initial_state(self, batch: int = 1, device=None):
        h = self.cfg.lstm_hidden
        return [
            (torch.zeros(batch, h, device=device), torch.zeros(batch, h, device=device))
            for _ in self.lstm.layers
        ]

    @torch.no_grad()
    def step(
        self,
        joints_raw: torch.Tensor,
        image: torch.Tensor | None,
        state,
        features: torch.Tensor | None = None,
    ):
        """One 50 Hz step: (B, 24) raw features and (B, 64, 64, 3) uint8 frame (or its (B, 32)
        image features) -> (B, 24) denormalised prediction and the new state. Same outputs as
        :meth:`forward`."""
        if self._fused is None:
            self.fuse()
        z = self.encode(image) if features is None else features
        x = (joints_raw - self.in_mean) / self.in_std
        weights, biases = self._fused
        x, hs, cs = _stack_step(
            x,
            z,
            [h for h, _ in state],
            [c for _, c in state],
            weights,
            biases,
            list(self.lstm.mask[:-1]),
        )
        new_state = list(zip(hs, cs, strict=True))
        out_in = torch.cat([x, z], dim=1) if self.lstm.mask[-1] else x
        y = self.lstm.output(out_in)
        return y * self.out_std + self.out_mean, new_state
