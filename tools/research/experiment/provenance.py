"""Where a result came from: the commit, the releases that set the numbers, the machine, and
``OUT/manifest.json`` with every command and each stage's wall time; the wall budget."""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import time
from dataclasses import asdict
from pathlib import Path

from tools.research.experiment.protocol import Protocol

#: The repository's root (git commit, subprocess working directory).
ROOT = Path(__file__).resolve().parents[3]


def log(message: str) -> None:
    print(f"[{time.strftime('%H:%M:%S')}] {message}", flush=True)


def git_commit() -> str:
    try:
        sha = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=ROOT,
            capture_output=True,
            text=True,
        ).stdout.strip()
        return sha + ("+dirty" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


#: The packages whose release changes the numbers: the physics (a new MuJoCo release moved
#: re-collected demonstrations' tracking error by up to 0.1 %), the dynamics and the training.
RESULT_PACKAGES = ("mujoco", "pin", "torch", "numpy", "h5py")


def package_versions() -> dict[str, str | None]:
    """The installed release of each of RESULT_PACKAGES (None where it is not installed)."""
    from importlib import metadata

    versions: dict[str, str | None] = {}
    for name in RESULT_PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return versions


def cpu_capability() -> str | None:
    """The vector instruction set torch's CPU kernels use here (e.g. AVX2, AVX512)."""
    import torch

    return torch.backends.cpu.get_cpu_capability()


def cpu_model() -> str | None:
    """The CPU's model name (Linux ``/proc/cpuinfo``): training speed differs by about 2x
    between the machines this project runs on (an AMX Xeon, an AMD EPYC), so timings name it."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return None


class Manifest:
    """``OUT/manifest.json``, rewritten after every stage (atomically)."""

    def __init__(self, path: Path, protocol: Protocol) -> None:
        self.path = path
        self.data = json.loads(path.read_text()) if path.exists() else {}
        self.data.setdefault("stages", {})
        self.data.setdefault("commands", [])
        self.data["protocol"] = asdict(protocol)
        self.data.setdefault("invocations", []).append(
            {
                "argv": sys.argv,
                "commit": git_commit(),
                "started": time.strftime("%FT%TZ"),
                "packages": package_versions(),
            }
        )
        self.data["machine"] = {
            "platform": platform.platform(),
            "processor": platform.processor() or platform.machine(),
            "cpu_model": cpu_model(),
            # "AMD EPYC" alone does not tell AVX2 from AVX-512 (bf16 is emulated on the first:
            # BENCHMARKS.md), and the kernels torch picks, so the closed loop's last bits.
            "cpu_capability": cpu_capability(),
            "cpus": os.cpu_count(),
            "python": platform.python_version(),
        }

    def stage(self, name: str, seconds: float, **info) -> None:
        """Add ``seconds`` to the stage's total over every invocation of this folder, and to
        this invocation's own ``stage_seconds``, so a table resumed over several invocations
        still says how long each took."""
        entry = self.data["stages"].setdefault(name, {"seconds": 0.0})
        entry["seconds"] = entry.get("seconds", 0.0) + seconds
        entry.update(info)
        own = self.data["invocations"][-1].setdefault("stage_seconds", {})
        own[name] = own.get(name, 0.0) + seconds
        self.save()

    def command(self, argv: list[str]) -> None:
        self.data["commands"].append(" ".join(str(a) for a in argv))
        self.save()

    def save(self) -> None:
        tmp = self.path.with_suffix(".tmp")
        tmp.write_text(json.dumps(self.data, indent=1) + "\n")
        tmp.replace(self.path)


class Budget:
    """The run's wall-time budget: a stage is not started once it is spent."""

    def __init__(self, minutes: float | None) -> None:
        self.minutes, self.start = minutes, time.perf_counter()

    def left_minutes(self) -> float:
        if self.minutes is None:
            return float("inf")
        return self.minutes - (time.perf_counter() - self.start) / 60.0

    def check(self, stage: str) -> None:
        if self.left_minutes() <= 0:
            raise BudgetSpent(stage)


class BudgetSpent(RuntimeError):
    pass
