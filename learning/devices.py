"""Where training runs: the device, torchrun's process group, and the checks a device needs
before a run starts (a C++ compiler for torch.compile, native bfloat16 for encoder_bf16)."""

from __future__ import annotations

import os
from dataclasses import dataclass

import torch

from learning.config import Config, ConfigError


@dataclass
class Distributed:
    rank: int = 0
    world: int = 1

    @property
    def main(self) -> bool:
        return self.rank == 0


def setup_distributed(device: torch.device) -> Distributed:
    """Join the torchrun process group when launched by torchrun; otherwise one process."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        return Distributed()
    import torch.distributed as dist

    if not dist.is_initialized():
        dist.init_process_group("nccl" if device.type == "cuda" else "gloo")
    return Distributed(dist.get_rank(), dist.get_world_size())


def pick_device(name: str | None = None) -> torch.device:
    """``name`` (``cuda`` under torchrun: the GPU of this rank's LOCAL_RANK), else CUDA when
    present (the same), else the CPU."""
    if name == "cuda" and "LOCAL_RANK" in os.environ:
        return torch.device(f"cuda:{int(os.environ['LOCAL_RANK'])}")
    if name:
        return torch.device(name)
    if torch.cuda.is_available():
        local = int(os.environ.get("LOCAL_RANK", "0"))
        return torch.device(f"cuda:{local}")
    return torch.device("cpu")


def require_compiler() -> None:
    """torch.compile on a CPU builds C++: fail before training, not in its first step."""
    from torch._inductor.cpp_builder import get_cpp_compiler

    try:
        get_cpp_compiler()  # searches the toolchain the compile would use (CXX, g++, ...)
    except Exception as exc:
        raise ConfigError(
            f"train.encoder_compile needs a C++ compiler for torch.compile ({exc}); install "
            "one or set encoder_compile = false in the [train] table of --config (speed only)"
        ) from None


def emulated_bf16_warning(config: Config, device: torch.device) -> str | None:
    """A warning when ``encoder_bf16`` asks a CPU without native bfloat16 for it.

    oneDNN then emulates bf16 in float32 with conversions around every convolution: on an AMD EPYC
    with AVX2 only (Zen 3) the first spatial-softmax epoch of the ``table1`` preset took 410 s under
    bf16 (results/README.md: table1_select). The setting is kept (it changes the encoder's numerics,
    so it stays what the configuration says); the warning names the fix."""
    if not config.train.encoder_bf16 or device.type != "cpu":
        return None
    if torch.ops.mkldnn._is_mkldnn_bf16_supported():
        return None
    capability = torch.backends.cpu.get_cpu_capability()
    return (
        f"warning: [train] encoder_bf16 is on, but this CPU ({capability}) has no native "
        "bfloat16: the encoder's convolutions are emulated and much slower than float32; set "
        "[train] encoder_bf16 = false in --config (BENCHMARKS.md, trainer), or "
        "encoder_bf16_emulated = true for bfloat16's rounding at about float32's speed"
    )
