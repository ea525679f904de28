"""Model and training configuration: dataclasses with presets ``paper``, ``cpu`` and ``smoke``.

The paper fixes (Method; Training): 64x64x3 images; CNN+MLP with three 4x4 stride-2 convolutions
and fully connected layers of 1024 and 32 units; CNN+spatial softmax with four 3x3 stride-1
convolutions and 16 keypoints (32 features); an LSTM of 6 layers x 400 units with 24 joint
inputs + 32 image features and 24 outputs; MSE loss, Adam with learning rate 0.001, batch 16,
5000 epochs, input noise of variance 0.01. The paper does not give channel counts; ours are
below. ``cpu`` keeps the structure at a size that trains in minutes on 2 cores; ``smoke`` is for
tests.
"""

from __future__ import annotations

import tomllib
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any, ClassVar

from controllers.hybrid import RESPONSE_SIZE

ENCODERS = ("mlp", "spatial-softmax")
PRESETS = ("paper", "table1", "cpu", "smoke")
NOISE_SPACES = ("raw", "normalised")
COMMAND_LOSSES = ("mse", "l1")
#: Which camera frame the policy sees at step t: ``live`` the frame of step t (the paper), or
#: ``first`` the episode's first frame at every step (a diagnostic, see ModelConfig).
IMAGE_FRAMES = ("live", "first")
IMAGE_FEATURES = 32  # paper: 32 image features for both encoders
JOINT_FEATURES = RESPONSE_SIZE  # (theta, omega, tau^res) x 8: controllers.hybrid's layout


#: Training settings that change only how fast the same function and gradients are computed:
#: a checkpoint trained with other values resumes, and a finished run is reused, under any.
SPEED_ONLY_TRAIN_FIELDS = ("encoder_chunk_frames", "encoder_compile")


class ConfigError(ValueError):
    """A configuration value is missing or invalid."""


@dataclass(frozen=True)
class ModelConfig:
    """The each-layer-input LSTM policy (the paper's; family ``lstm``)."""

    FAMILY: ClassVar[str] = "lstm"

    encoder: str = "mlp"
    lstm_layers: int = 6
    lstm_hidden: int = 400
    #: Where the image features enter: one flag per LSTM layer plus one for the output layer.
    #: None means "from each_layer_input": all True (on) or only the first layer (off).
    feature_mask: tuple[bool, ...] | None = None
    each_layer_input: bool = True
    # Channel counts are ours (the paper gives none): small enough that one policy step at
    # batch 1 stays near a millisecond on a CPU (BENCHMARKS.md).
    mlp_channels: tuple[int, ...] = (16, 32, 32)  # three 4x4 stride-2 convolutions
    mlp_hidden: int = 1024
    ss_channels: tuple[int, ...] = (16, 16, 16, 16)  # four 3x3 stride-1 convolutions
    ss_temperature: float = 0.1  # initial softmax temperature (learnable)
    #: ``live`` (the paper): the image of the current step. ``first``: the episode's first
    #: image at every step, in training and at run time. The first image already shows where
    #: the object is; what it no longer shows is the arm moving, a noise-free copy of the joint
    #: inputs that the input noise does not reach (results/README.md: demos_x2).
    image_frames: str = "live"
    #: Horizons (50 Hz steps, each >= 2) of an extra training target: a linear head beside the
    #: output layer predicts the leader's features that many steps ahead, and its MSE joins the loss
    #: (TrainConfig.future_loss_weight). Not the paper's (it trains on the next step only): the
    #: next-step loss is paid almost entirely by following the arm, so it hardly asks where the
    #: object is (results/README.md: open_questions: what the next-step loss asks of the image); the
    #: leader 0.2-2 s ahead depends on it. The policy's command stays the next-step output. () = off
    #: (the paper).
    future_steps: tuple[int, ...] = ()
    #: Side of a downsampled image (pixels, dividing 64) that a linear decoder reconstructs from the
    #: 32 image features in training, its MSE joining the loss with
    #: TrainConfig.reconstruction_loss_weight: the spatial autoencoder of Finn et al. 2016, which
    #: the paper cites for spatial softmax. Not in the paper's training (it states the next-step MSE
    #: only): with the next-step loss alone, spatial-softmax keypoints can settle on the arm and
    #: none on the object (tools/research/keypoints.py; results/README.md: image_noise), and a
    #: reconstruction needs the object's place. 0 = off (the paper). Not used at run time.
    reconstruction_size: int = 0

    def mask(self) -> tuple[bool, ...]:
        if self.feature_mask is not None:
            return tuple(bool(m) for m in self.feature_mask)
        if self.each_layer_input:
            return (True,) * (self.lstm_layers + 1)
        return (True,) + (False,) * self.lstm_layers

    def validate(self) -> None:
        if self.encoder not in ENCODERS:
            raise ConfigError(f"encoder must be one of {ENCODERS}, got {self.encoder!r}")
        if self.image_frames not in IMAGE_FRAMES:
            raise ConfigError(
                f"image_frames must be one of {IMAGE_FRAMES}, got {self.image_frames!r}"
            )
        if self.lstm_layers < 1 or self.lstm_hidden < 1:
            raise ConfigError("lstm_layers and lstm_hidden must be >= 1")
        if len(self.mask()) != self.lstm_layers + 1:
            raise ConfigError(
                f"feature_mask needs {self.lstm_layers + 1} flags (one per LSTM "
                f"layer and the output layer), got {len(self.mask())}"
            )
        if any(int(h) != h or h < 2 for h in self.future_steps) or len(
            set(self.future_steps)
        ) != len(self.future_steps):
            raise ConfigError(
                "future_steps: distinct whole numbers of 50 Hz steps, each >= 2 (1 is the "
                f"next-step output itself), got {list(self.future_steps)}"
            )
        if self.reconstruction_size < 0 or (
            self.reconstruction_size and 64 % self.reconstruction_size
        ):
            raise ConfigError(
                "reconstruction_size: 0 (off) or a divisor of the 64-pixel image side, got "
                f"{self.reconstruction_size}"
            )
        if len(self.mlp_channels) != 3:
            raise ConfigError("mlp_channels: the CNN+MLP encoder has exactly 3 convolutions")
        if len(self.ss_channels) != 4 or self.ss_channels[-1] != IMAGE_FEATURES // 2:
            raise ConfigError(
                "ss_channels: 4 convolutions, the last with 16 channels "
                "(16 keypoints = 32 features)"
            )


@dataclass(frozen=True)
class TrainConfig:
    """Training of the LSTM family (``[train]``); the defaults are the paper's where it gives
    one. Why each option exists and what it was measured to do: docs/training.md, the
    training options."""

    epochs: int = 5000
    batch_size: int = 16
    lr: float = 1e-3
    input_noise_var: float = 0.01  # paper: variance 0.01, before normalisation
    seed: int = 0
    std_floor: float = 1e-3  # features with a smaller std are normalised by this
    max_minutes: float | None = None  # stop (and save) after this much training time
    checkpoint_every: int = 1  # epochs between last.pt saves
    #: Also keep every N-th epoch's weights as ``epoch_NNNN.pt``, and the final one (0 = off).
    keep_every: int = 0
    #: Sequences per batch drawn from one demonstration; 1 = the paper's plain shuffle.
    offsets_per_batch: int = 1
    #: Input noise in the signals' own units ("raw", the paper) or after normalisation.
    input_noise_space: str = "raw"
    #: The image encoder under bfloat16 autocast in training (inference stays float32).
    encoder_bf16: bool = False
    #: encoder_bf16's rounding without its arithmetic (float32 compute; for CPUs without bf16).
    encoder_bf16_emulated: bool = False
    #: Encode a batch's frames in chunks of this many, recomputed in backward (0 = all at once).
    encoder_chunk_frames: int = 0
    #: The encoder through torch.compile in training (speed only; needs a C++ compiler).
    encoder_compile: bool = False
    #: Random temporal clipping: windows of at least this many steps (0 = whole sequences).
    clip_min_steps: int = 0
    #: Random pad-and-crop image shift of up to this many pixels, per sequence (0 = off).
    image_shift_px: int = 0
    #: Variance of noise on the pixel intensities in [0, 1] at each training step (0 = off).
    image_noise_var: float = 0.0
    #: Variance of noise on the 32 image features at each training step (0 = off).
    image_feature_noise_var: float = 0.0
    #: Weight of the reconstruction MSE (ModelConfig.reconstruction_size) against the next step's.
    reconstruction_loss_weight: float = 1.0
    #: Weight of the future head's MSE (ModelConfig.future_steps) against the next step's.
    future_loss_weight: float = 0.1
    #: Clip the global gradient norm to this before each step (0 = off, as the paper).
    grad_clip_norm: float = 0.0
    #: Leave each detoured demonstration's way to its decoy out of the loss (inputs kept).
    skip_decoy_leg: bool = False
    #: The loss on the command outputs: "mse" (the paper's) or "l1" (ACT's).
    command_loss: str = "mse"

    def validate(self) -> None:
        if self.encoder_chunk_frames < 0:
            raise ConfigError(
                f"encoder_chunk_frames must be >= 0 (0 = whole batch), got "
                f"{self.encoder_chunk_frames}"
            )
        if self.clip_min_steps < 0:
            raise ConfigError(f"clip_min_steps must be >= 0, got {self.clip_min_steps}")
        if self.encoder_bf16 and self.encoder_bf16_emulated:
            raise ConfigError(
                "encoder_bf16 and encoder_bf16_emulated are exclusive: the first computes the "
                "encoder in bfloat16, the second rounds to it in float32; set one"
            )
        if not 0 <= self.image_shift_px <= 16:
            raise ConfigError(f"image_shift_px must be in 0..16, got {self.image_shift_px}")
        if self.command_loss not in COMMAND_LOSSES:
            raise ConfigError(
                f"command_loss must be one of {COMMAND_LOSSES}, got {self.command_loss!r}"
            )
        if self.input_noise_space not in NOISE_SPACES:
            raise ConfigError(
                f"input_noise_space must be one of {NOISE_SPACES}, got {self.input_noise_space!r}"
            )
        if self.epochs < 1 or self.batch_size < 1 or self.offsets_per_batch < 1:
            raise ConfigError("epochs, batch_size and offsets_per_batch must be >= 1")
        if self.keep_every < 0:
            raise ConfigError(f"keep_every must be >= 0 (0 = off), got {self.keep_every}")
        if not self.grad_clip_norm >= 0:
            raise ConfigError(f"grad_clip_norm must be >= 0 (0 = off), got {self.grad_clip_norm}")
        if not self.future_loss_weight >= 0:
            raise ConfigError(f"future_loss_weight must be >= 0, got {self.future_loss_weight}")
        if not self.reconstruction_loss_weight >= 0:
            raise ConfigError(
                f"reconstruction_loss_weight must be >= 0, got {self.reconstruction_loss_weight}"
            )
        if not self.image_feature_noise_var >= 0:
            raise ConfigError(
                f"image_feature_noise_var must be >= 0 (0 = off), got "
                f"{self.image_feature_noise_var}"
            )
        if not self.image_noise_var >= 0:
            raise ConfigError(f"image_noise_var must be >= 0 (0 = off), got {self.image_noise_var}")
        if not (self.lr > 0 and self.input_noise_var >= 0):
            raise ConfigError("lr must be > 0 and input_noise_var >= 0")


#: The policy family a checkpoint or configuration without a ``family`` key belongs to.
DEFAULT_FAMILY = "lstm"


@dataclass(frozen=True)
class Config:
    """A policy family's model configuration and the training settings.

    The family is the model configuration's (its class attribute ``FAMILY``); ``to_dict``
    writes it as a top-level ``family`` key for every family but the each-layer LSTM, so the
    configurations of every checkpoint written before families existed read back unchanged.
    """

    model: Any = field(default_factory=ModelConfig)
    train: TrainConfig = field(default_factory=TrainConfig)

    @property
    def family(self) -> str:
        return getattr(self.model, "FAMILY", DEFAULT_FAMILY)

    def to_dict(self) -> dict:
        data = {"model": asdict(self.model), "train": asdict(self.train)}
        if self.family != DEFAULT_FAMILY:
            data = {"family": self.family, **data}
        return data

    @classmethod
    def from_dict(
        cls,
        data: dict,
        source: str = "config",
        model: type | None = None,
        train: type | None = None,
    ) -> Config:
        """A configuration from ``{"model": {...}, "train": {...}}`` into the dataclasses
        ``model`` and ``train`` (default: the lstm family's). A top-level ``family`` must be
        theirs; learning.families.config_from_dict picks the classes from the registry."""
        data = dict(data)
        model = model or ModelConfig
        train = train or TrainConfig
        name = data.pop("family", DEFAULT_FAMILY)
        if name != getattr(model, "FAMILY", DEFAULT_FAMILY):
            raise ConfigError(
                f"{source}: family {name!r}, but read as a {model.__name__} (family "
                f"{getattr(model, 'FAMILY', DEFAULT_FAMILY)!r}); load it with "
                "learning.families.config_from_dict"
            )
        sections = {"model": model, "train": train}
        unknown = set(data) - set(sections)
        if unknown:
            raise ConfigError(f"{source}: unknown section(s) {sorted(unknown)}")
        parts = {}
        for section, kind in sections.items():
            values = dict(data.get(section, {}))
            if not isinstance(values, dict):
                raise ConfigError(f"{source}: [{section}] must be a table")
            known = {f.name for f in fields(kind)}
            bad = set(values) - known
            if bad:
                raise ConfigError(f"{source}: [{section}] unknown field(s) {sorted(bad)}")
            for key, value in values.items():
                if isinstance(value, list):
                    values[key] = tuple(value)
            try:
                parts[section] = kind(**values)
            except TypeError as exc:
                raise ConfigError(f"{source}: [{section}] {exc}") from None
        config = cls(**parts)
        config.validate()
        return config

    def validate(self) -> None:
        self.model.validate()
        self.train.validate()

    @classmethod
    def load(cls, path: str | Path) -> Config:
        """A configuration from TOML alone (missing fields keep the dataclass defaults)."""
        return cls.from_dict(read_toml(path), str(path))

    def overridden(self, path: str | Path) -> Config:
        """This configuration with the fields a TOML file sets replaced, validated once as a
        whole (so ``feature_mask`` is checked against this preset's number of layers). A
        top-level ``family`` must name this configuration's family."""
        merged = self.to_dict()
        for section, values in read_toml(path).items():
            if section == "family":
                if values != self.family:
                    raise ConfigError(
                        f"{path}: family = {values!r}, but the preset is of family "
                        f"{self.family!r}; pass --family {values} to bilateral-train"
                    )
                continue
            if not isinstance(values, dict):
                raise ConfigError(f"{path}: [{section}] must be a table")
            merged.setdefault(section, {}).update(values)
        return Config.from_dict(merged, str(path), type(self.model), type(self.train))


def read_toml(path: str | Path) -> dict:
    path = Path(path)
    try:
        return tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML ({exc})") from None


def preset(name: str, encoder: str = "mlp", each_layer_input: bool = True) -> Config:
    if name == "paper":
        model = ModelConfig()
        train = TrainConfig()
    elif name == "table1":
        # The CPU reproduction of Table I: the paper's structure (6 LSTM layers, the image at
        # every layer and the output layer, both encoders as described), widths shrunk to fit
        # a 2-core machine and a 5 MB checkpoint (README: the CPU reproduction preset).
        model = ModelConfig(
            lstm_layers=6,
            lstm_hidden=96,
            mlp_channels=(8, 16, 16),
            mlp_hidden=512,
            ss_channels=(8, 8, 8, 16),
        )
        train = TrainConfig(
            epochs=300,
            # 2 demonstrations x all 10 phase offsets per batch: each frame is encoded once per
            # epoch (the paper: batch 16, plain shuffle; README gives the trade).
            batch_size=20,
            offsets_per_batch=10,
            encoder_bf16=True,
        )
        if encoder == "spatial-softmax":
            # Its four full-resolution convolutions dominate CPU training: 32-frame chunks
            # recomputed in the backward pass and a compiled encoder, x1.55 per epoch in use
            # (x1.2-1.9 in bench_train; BENCHMARKS.md: trainer). CNN+MLP's maps are small and
            # the same settings slow it down.
            train = replace(train, encoder_chunk_frames=32, encoder_compile=True)
    elif name == "cpu":
        model = ModelConfig(
            lstm_layers=4,
            lstm_hidden=96,
            mlp_channels=(8, 16, 16),
            mlp_hidden=128,
            ss_channels=(8, 8, 8, 16),
        )
        train = TrainConfig(epochs=300, batch_size=8, offsets_per_batch=4)
    elif name == "smoke":
        model = ModelConfig(
            lstm_layers=2,
            lstm_hidden=16,
            mlp_channels=(4, 4, 8),
            mlp_hidden=32,
            ss_channels=(4, 4, 4, 16),
        )
        train = TrainConfig(epochs=3)
    else:
        raise ConfigError(f"unknown preset {name!r}; expected one of {PRESETS}")
    config = Config(replace(model, encoder=encoder, each_layer_input=each_layer_input), train)
    config.validate()
    return config
