"""Reproduce the paper's Table I in simulation, end to end and resumable.

The paper's protocol (Task design; Dataset; Training; Table I): 20 training + 5 validation
demonstrations at object positions 0..4 (4 + 1 per position); four models, CNN+MLP and
CNN+spatial softmax, each with and without each-layer input, trained on the same data with the
same seeds; each evaluated at the 11 positions -0.5..4.5 x 5 trials with the same seeded
perturbations; the attribution matrix of each; one report.

Stages (each resumable: a killed run continues where it was when started again with the same
``--out``):

1. ``collect``: ``OUT/data/`` (kept when it already holds the protocol's 25 demonstrations);
2. ``train``: ``OUT/runs/<encoder>-<w|wo>-s<seed>/``, ``--parallel`` trainings at a time as
   ``bilateral-train`` processes (``--resume`` when a run has a ``last.pt``), each with its wall
   budget; ``done.json`` marks a finished training;
3. ``select`` (only with ``--validation-seed``): each model's seeds rolled out at the training
   positions with that perturbation seed (``bilateral-select``), ``OUT/selection/<model>/``;
   the report's section names each model's seed that validates best, with every seed's score;
4. ``eval``: one ``bilateral-eval`` table of every trained model (rows = models x seeds),
   ``OUT/success.{json,csv,md,png}``; finished rollouts are reused on resume;
5. ``ensemble`` (only with ``--ensemble``): per model with two or more finished seeds, the
   ensemble of all of them (``learning.ensemble``: the uniform mean of their commands), file
   ``OUT/ensembles/<model>-x<K>-s<seeds>.toml``, rolled out with the table's positions, trials
   and perturbations into ``OUT/ensembles/success.*``; reported as a separate recipe;
6. ``attribution``: ``OUT/attribution/<run>.{npy,png}`` over that model's evaluation rollouts;
7. ``report``: ``OUT/report.md`` (our table beside the paper's, per position; spread over seeds;
   the attribution heatmaps; loss curves; diagnostics of what fails) and ``OUT/manifest.json``
   (commit, commands, configs, dataset summary, wall time per stage, machine). The evaluated
   checkpoints are copied (weights only) to ``OUT/models/`` when each is at most 5 MB, and
   each ensemble file again there, naming those copies.

Which checkpoint is evaluated is fixed before the evaluation (``--checkpoint``, default
``last``: the paper argues that a low next-step validation loss can mean the model ignores the
image, so the best-validation checkpoint is not preferred a priori).

``--recipe NAME`` takes the protocol's settings from ``tools/research/recipes/NAME.toml`` (flags given
beside it override them); ``recon_800`` is the project's recipe (README: Where the goal stands).

    python tools/research/reproduce_table1.py --out results/table1            # CPU preset `table1`
    python tools/research/reproduce_table1.py --out runs/recipe --recipe recon_800
    python tools/research/reproduce_table1.py --out runs/paper --preset paper  # the paper's sizes, GPU
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # before MuJoCo loads: headless rendering

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from dataclasses import asdict, dataclass, field, replace  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from learning.evaluate import PAPER_TABLE1 as PAPER_TABLE  # noqa: E402
from learning.evaluate import PAPER_TABLE1_POSITIONS as PAPER_POSITIONS  # noqa: E402

ENCODER_LABEL = {"mlp": "CNN + MLP", "spatial-softmax": "CNN + spatial softmax"}
MAX_COMMITTED_MB = 5.0


@dataclass(frozen=True)
class Variant:
    """One model of a study: encoder, each-layer input, and the TOML fields set on top of the
    preset (``[model]`` / ``[train]``). Runs are named ``<name>-s<seed>``."""

    name: str
    encoder: str
    each: bool
    label: str = ""
    #: Where the image enters, by name (MASKS; resolved for the preset's number of layers);
    #: "" = from ``each``.
    mask: str = ""
    train: tuple = ()  # ((field, value), ...) for [train]
    model: tuple = ()  # ((field, value), ...) for [model], on top of the mask
    #: Budget unit: once the wall budget is spent, a (group, seed) whose first training has
    #: begun is still finished, no other is begun (Table I: one group, so a seed's four models
    #: are always complete; the open questions: one group per question).
    group: str = "table1"

    def overrides(self, layers: int) -> dict:
        """The TOML tables this variant sets, for a model of ``layers`` LSTM layers."""
        parts = {}
        if self.mask:
            parts["model"] = {"feature_mask": list(MASKS[self.mask](layers))}
        if self.model:
            parts.setdefault("model", {}).update(dict(self.model))
        if self.train:
            parts["train"] = dict(self.train)
        return parts


#: Image-input masks by name: one flag per LSTM layer, then the output layer's.
MASKS = {
    "output": lambda n: [False] * n + [True],
    "first-output": lambda n: [True] + [False] * (n - 1) + [True],
    "first-half": lambda n: [k < n // 2 for k in range(n)] + [False],
    "second-half": lambda n: [k >= n // 2 for k in range(n)] + [False],
}


#: The paper's Table I: both encoders, without and with each-layer input.
TABLE1 = (
    Variant("mlp-wo", "mlp", False, "CNN + MLP, w/o"),
    Variant("mlp-w", "mlp", True, "CNN + MLP, w/"),
    Variant("ss-wo", "spatial-softmax", False, "CNN + spatial softmax, w/o"),
    Variant("ss-w", "spatial-softmax", True, "CNN + spatial softmax, w/"),
)

#: Clipping window: at least 2 s of the 50 Hz sequences (README: random temporal clipping).
CLIP_MIN_STEPS = 100
#: Image shift: +-2 px, under half the object's ~6 px width; the object moves ~2.5 px per grid
#: unit in the 64x64 image, so a larger shift would blur where it is (README: image shift).
SHIFT_PX = 2


#: The future target's horizons in 50 Hz steps (0.2, 0.5, 1, 2 s): from the next step's scale
#: out to the approach, whose direction is where the object is (1-3 s into the task).
FUTURE_STEPS = (10, 25, 50, 100)


#: The paper's open questions (Conclusion) and image augmentation, on the encoder that did
#: better in results/table1 (CNN+MLP); the first and last masks are Table I's w/o and w/ runs.
OPEN_QUESTIONS = (
    Variant("mlp-wo", "mlp", False, "first layer only (= w/o)", group="layers"),
    Variant("mlp-w", "mlp", True, "every layer + output (= w/)", group="layers"),
    Variant(
        "mlp-w-clip",
        "mlp",
        True,
        "w/, clipped",
        train=(("clip_min_steps", CLIP_MIN_STEPS),),
        group="clip",
    ),
    Variant(
        "mlp-wo-clip",
        "mlp",
        False,
        "w/o, clipped",
        train=(("clip_min_steps", CLIP_MIN_STEPS),),
        group="clip",
    ),
    Variant("mlp-output", "mlp", True, "output layer only", mask="output", group="layers"),
    Variant(
        "mlp-first-output",
        "mlp",
        True,
        "first layer + output",
        mask="first-output",
        group="layers",
    ),
    Variant(
        "mlp-first-half",
        "mlp",
        True,
        "first half of the LSTM layers",
        mask="first-half",
        group="layers",
    ),
    Variant(
        "mlp-second-half",
        "mlp",
        True,
        "second half of the LSTM layers",
        mask="second-half",
        group="layers",
    ),
    Variant(
        "mlp-w-shift",
        "mlp",
        True,
        f"w/, shift +-{SHIFT_PX} px",
        train=(("image_shift_px", SHIFT_PX),),
        group="shift",
    ),
    Variant(
        "mlp-wo-shift",
        "mlp",
        False,
        f"w/o, shift +-{SHIFT_PX} px",
        train=(("image_shift_px", SHIFT_PX),),
        group="shift",
    ),
    # The input-noise candidate at full length (a 58-epoch pilot was inconclusive):
    # the paper's variance 0.01 drawn after normalisation instead of in raw units.
    Variant(
        "mlp-w-noise-norm",
        "mlp",
        True,
        "w/, noise after normalisation",
        train=(("input_noise_space", "normalised"),),
        group="noise",
    ),
    # Normalised noise (weaker on the joints that move) made it worse (results/open_questions):
    # the other direction, the paper's raw-unit noise at twice its standard deviation.
    Variant(
        "mlp-w-noise-x2",
        "mlp",
        True,
        "w/, noise std x2 (variance 0.04)",
        train=(("input_noise_var", 0.04),),
        group="noise",
    ),
    # x2 did better than the paper's noise (results/open_questions); the next point of the
    # dose response, three times the paper's standard deviation.
    Variant(
        "mlp-w-noise-x3",
        "mlp",
        True,
        "w/, noise std x3 (variance 0.09)",
        train=(("input_noise_var", 0.09),),
        group="noise",
    ),
    # The image as a noise-free view of the arm (results/demos_x2/analysis.md): the policy
    # sees the episode's first frame at every step, which shows where the object is and not
    # how the arm moves, so the joint state comes only from the noisy joint inputs.
    Variant(
        "mlp-w-first-frame",
        "mlp",
        True,
        "w/, first frame held",
        model=(("image_frames", "first"),),
        group="first-frame",
    ),
    Variant(
        "mlp-wo-first-frame",
        "mlp",
        False,
        "w/o, first frame held",
        model=(("image_frames", "first"),),
        group="first-frame",
    ),
    # A training signal for where the object is (results/open_questions: what the next-step
    # loss asks of the image): a head beside the output layer also predicts the leader 0.2,
    # 0.5, 1 and 2 s ahead (learning.config: future_steps). The paper's structure, noise and
    # next-step command are unchanged; only the loss gains a term.
    Variant(
        "mlp-w-future",
        "mlp",
        True,
        "w/, + future target (0.2-2 s)",
        model=(("future_steps", FUTURE_STEPS),),
        group="future",
    ),
    # The same target with the best CNN+MLP mask of question 1 (layers 4-6).
    Variant(
        "mlp-second-half-future",
        "mlp",
        True,
        "second half of the LSTM layers, + future target (0.2-2 s)",
        mask="second-half",
        model=(("future_steps", FUTURE_STEPS),),
        group="future",
    ),
    # The same target on spatial softmax, at Table I's ss-w budget (55 minutes).
    Variant(
        "ss-w-future",
        "spatial-softmax",
        True,
        "spatial softmax, w/, + future target (0.2-2 s)",
        model=(("future_steps", FUTURE_STEPS),),
        group="future",
    ),
    # Do the levers add up? Each was found on the 11 x 5 evaluations at --eval-seed 0, so the
    # combinations are judged, beside their parts, at a fresh evaluation seed
    # (results/combined). First with the paper's structure (every layer + output) ...
    Variant(
        "mlp-w-noise-x2-future",
        "mlp",
        True,
        "w/, noise std x2 + future target (0.2-2 s)",
        train=(("input_noise_var", 0.04),),
        model=(("future_steps", FUTURE_STEPS),),
        group="combined",
    ),
    # ... then with question 1's best mask (layers 4-6).
    Variant(
        "mlp-second-half-noise-x2",
        "mlp",
        True,
        "second half of the LSTM layers, noise std x2",
        mask="second-half",
        train=(("input_noise_var", 0.04),),
        group="combined",
    ),
    # The best CNN+MLP mask on the other encoder (its baselines: results/table1's ss runs).
    # Table I's own runs (same configuration, so --reuse copies them), relabelled for this table.
    replace(TABLE1[2], label="spatial softmax, w/o", group="ss-layers"),
    replace(TABLE1[3], label="spatial softmax, w/", group="ss-layers"),
    Variant(
        "ss-second-half",
        "spatial-softmax",
        True,
        "spatial softmax, second half of the LSTM layers",
        mask="second-half",
        group="ss-layers",
    ),
    # Training length, the lever results/table1 could not afford for spatial softmax (111-123
    # epochs in its 55-minute budget): both spatial-softmax models at the CNN+MLP's 300 epochs.
    # Run with --train-minutes 0 0 so the wall budget does not cut them.
    Variant(
        "ss-wo-300",
        "spatial-softmax",
        False,
        "spatial softmax, w/o, 300 epochs",
        train=(("epochs", 300),),
        group="length",
    ),
    Variant(
        "ss-w-300",
        "spatial-softmax",
        True,
        "spatial softmax, w/, 300 epochs",
        train=(("epochs", 300),),
        group="length",
    ),
)
STUDIES = {"table1": TABLE1, "open-questions": OPEN_QUESTIONS}


@dataclass
class Protocol:
    """Every setting of one reproduction; saved in the manifest."""

    study: str = "table1"  # the models: STUDIES[study]
    preset: str = "table1"
    positions: tuple[float, ...] = (0.0, 1.0, 2.0, 3.0, 4.0)
    per_position: int = 5  # paper: 4 training + 1 validation per position
    val_per_position: int = 1
    collect_seed: int = 0
    #: Segments whose end the simulated operator passes without stopping (bilateral-collect
    #: --flow-through); () = the default operator, every segment ending at rest.
    flow_through: tuple[str, ...] = ()
    #: Fraction of demonstrations with a corrective approach (bilateral-collect
    #: --detour-probability, bilateral.task.Detour); 0 = the paper's straight approach.
    detour_probability: float = 0.0
    seeds: tuple[int, ...] = (0, 1)
    #: Wall-time budget per training [min] by encoder (None: train the preset's epochs).
    #: The committed results/table1 run: CNN+MLP its 300 epochs, spatial softmax 55 minutes.
    train_minutes: dict = field(default_factory=lambda: {"mlp": None, "spatial-softmax": 55.0})
    #: Epochs per training by encoder ("mlp", "spatial-softmax"); an encoder not named (or
    #: None) trains the preset's.
    epochs: dict = field(default_factory=dict)
    #: The recipe file the settings came from (``--recipe``; tools/research/recipes/), or None.
    recipe: str | None = None
    #: TOML overriding the preset, by encoder ("mlp", "spatial-softmax"); an encoder not
    #: named (or None) trains the preset's own settings.
    config: dict = field(default_factory=dict)
    checkpoint: str = "last"  # last | best | average (of the newest average_last kept)
    average_last: int = 5
    eval_positions: tuple[float, ...] | None = None  # None: the paper's 11
    eval_trials: int = 5
    eval_seed: int = 0
    #: Perturbation seed of the closed-loop validation that chooses among each model's training
    #: seeds (stage ``select``, learning.selection); None: no selection (the paper's protocol).
    validation_seed: int | None = None
    validation_trials: int = 5  # per training position
    #: Stage ``ensemble``: per model, the uniform mean of the commands of all its finished
    #: seeds (learning.ensemble), evaluated like the table; a separate recipe, not a cell.
    ensemble: bool = False
    workers: int = 2
    parallel: int = 2  # trainings at a time
    threads: int = 1  # torch threads per training
    #: Demonstrations from another experiment directory (same protocol) instead of OUT/data.
    data: str | None = None
    #: Finished runs of an experiment on the same data to reuse by name (same configuration).
    reuse: str | None = None
    #: Only these variants of the study (None: all of them).
    only: tuple[str, ...] | None = None

    def variants(self) -> tuple[Variant, ...]:
        return tuple(v for v in STUDIES[self.study] if self.only is None or v.name in self.only)

    def epochs_for(self, encoder: str) -> int | None:
        """The epochs a training of this encoder is asked for (None: the preset's)."""
        return (self.epochs or {}).get(encoder) or None

    def config_for(self, encoder: str) -> str | None:
        """The TOML over the preset for a training of this encoder (None: the preset's)."""
        return (self.config or {}).get(encoder) or None

    def run_name(self, variant: Variant, seed: int) -> str:
        return f"{variant.name}-s{seed}"

    def data_dir(self, out: Path) -> Path:
        return Path(self.data) if self.data else out / "data"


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


# -------------------------------------------------------------------------------- stages
def stage_collect(out: Path, proto: Protocol, manifest: Manifest, progress: bool) -> dict:
    from bilateral.collect import collect
    from bilateral.task import Detour

    data = proto.data_dir(out)
    expected = len(proto.positions) * proto.per_position
    summary_path = data / "summary.json"
    if summary_path.exists():
        summary = json.loads(summary_path.read_text())
        flows = summary.get("operator", {}).get("flow_through", [""])
        if flows != [" ".join(proto.flow_through)]:
            raise SystemExit(
                f"reproduce_table1: error: {data}: its demonstrations were collected with "
                f"flow_through {flows} ('' = none), the protocol's is "
                f"{' '.join(proto.flow_through)!r}; use --flow-through to match or another --out"
            )
        detours = summary.get("operator", {}).get("detour_probability", [0.0])
        if detours != [proto.detour_probability]:
            raise SystemExit(
                f"reproduce_table1: error: {data}: its demonstrations were collected with "
                f"detour probability {detours}, the protocol's is {proto.detour_probability}; "
                "use --detour-probability to match or another --out"
            )
        if summary.get("total", {}).get("episodes") == expected:
            log(f"collect: {data} already holds {expected} demonstrations")
            return summary
        if summary.get("total", {}).get("episodes", 0) > 0 or proto.data:
            raise SystemExit(
                f"reproduce_table1: error: {data} holds {summary['total']['episodes']} "
                f"demonstrations, the protocol {expected}; use another --out"
            )
    if proto.data:
        raise SystemExit(f"reproduce_table1: error: --data {data}: no summary.json there")
    log(f"collect: {expected} demonstrations at positions {list(proto.positions)}")
    t0 = time.perf_counter()
    summary = collect(
        data,
        list(proto.positions),
        proto.per_position,
        proto.val_per_position,
        proto.collect_seed,
        progress=progress,
        flow_through=proto.flow_through,
        detour=Detour(probability=proto.detour_probability),
    )
    manifest.stage("collect", time.perf_counter() - t0, total=summary["total"])
    return summary


def variant_config(out: Path, proto: Protocol, variant: Variant) -> Path | None:
    """The TOML given to ``bilateral-train`` for a variant: the protocol's ``--config`` with the
    variant's fields set on top (``OUT/configs/<name>.toml``); None when neither sets any."""
    import tomllib

    from learning.config import preset

    merged: dict = {}
    config = preset(proto.preset, variant.encoder, variant.each)
    toml = proto.config_for(variant.encoder)
    if toml:
        merged = tomllib.loads(Path(toml).read_text())
        config = config.overridden(toml)
    for section, values in variant.overrides(config.model.lstm_layers).items():
        merged.setdefault(section, {}).update(values)
    if not merged:
        return None
    path = out / "configs" / f"{variant.name}.toml"
    path.parent.mkdir(exist_ok=True)
    text = write_toml(merged)
    if not path.exists() or path.read_text() != text:
        path.write_text(text)
    return path


def write_toml(data: dict) -> str:
    """Tables of scalars and lists (what a configuration holds) as TOML."""

    def value(v) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, (list, tuple)):
            return "[" + ", ".join(value(x) for x in v) + "]"
        if isinstance(v, str):
            return json.dumps(v)
        return repr(v)

    lines = []
    for section, values in data.items():
        lines += [f"[{section}]", *(f"{k} = {value(v)}" for k, v in values.items()), ""]
    return "\n".join(lines)


def _train_command(out: Path, proto: Protocol, variant: Variant, seed: int) -> list:
    run = out / "runs" / proto.run_name(variant, seed)
    cmd = [
        sys.executable,
        "-m",
        "learning.train",
        "--data",
        str(proto.data_dir(out)),
        "--preset",
        proto.preset,
        "--encoder",
        variant.encoder,
        "--each-layer-input" if variant.each else "--no-each-layer-input",
        "--seed",
        str(seed),
        "--out",
        str(run),
        "--no-progress",
    ]
    config = variant_config(out, proto, variant)
    if config is not None:
        cmd += ["--config", str(config)]
    if proto.epochs_for(variant.encoder):
        cmd += ["--epochs", str(proto.epochs_for(variant.encoder))]
    minutes = (proto.train_minutes or {}).get(variant.encoder)
    if minutes:
        cmd += ["--max-minutes", f"{minutes:g}"]
    if (run / "last.pt").exists():
        cmd.append("--resume")
    return cmd


def expected_config(out: Path, proto: Protocol, variant: Variant, seed: int) -> dict:
    """The configuration ``bilateral-train`` writes to ``config.json`` for this job."""

    from learning.config import Config, preset

    config = preset(proto.preset, variant.encoder, variant.each)
    toml = variant_config(out, proto, variant)
    if toml is not None:
        config = config.overridden(toml)
    overrides = {"seed": seed, "max_minutes": (proto.train_minutes or {}).get(variant.encoder)}
    if proto.epochs_for(variant.encoder):
        overrides["epochs"] = proto.epochs_for(variant.encoder)
    config = Config(config.model, replace(config.train, **overrides))
    return json.loads(json.dumps(config.to_dict()))


def _without_speed_fields(config: dict) -> dict:
    """A configuration without the settings that change only training speed."""
    from learning.config import SPEED_ONLY_TRAIN_FIELDS

    train = {k: v for k, v in config["train"].items() if k not in SPEED_ONLY_TRAIN_FIELDS}
    return {**config, "train": train}


def reuse_runs(out: Path, proto: Protocol, jobs: list, manifest: Manifest) -> None:
    """Copy finished runs of ``proto.reuse`` that this study needs: same name, same
    configuration, trained on a dataset with the same summary. Anything else is trained."""
    import shutil

    from learning.config import Config

    src_root = Path(proto.reuse)
    src_data = json.loads((src_root / "manifest.json").read_text()).get("protocol", {})
    src_summary = Path(src_data.get("data") or src_root / "data") / "summary.json"
    ours = proto.data_dir(out) / "summary.json"
    if not (src_summary.exists() and ours.exists()):
        raise SystemExit(f"reproduce_table1: error: --reuse {src_root}: no dataset summary")
    same_data = json.loads(src_summary.read_text()) == json.loads(ours.read_text())
    for variant, seed in jobs:
        name = proto.run_name(variant, seed)
        src, dst = src_root / "runs" / name, out / "runs" / name
        if dst.exists() or not (src / "done.json").exists():
            continue
        # Fields added since that run was trained take their defaults (off = the same training).
        config = Config.from_dict(json.loads((src / "config.json").read_text()), str(src))
        config = json.loads(json.dumps(config.to_dict()))
        if not same_data or _without_speed_fields(config) != _without_speed_fields(
            expected_config(out, proto, variant, seed)
        ):
            log(f"train: {src} differs from {name} (data or configuration); not reused")
            continue
        shutil.copytree(src, dst)
        (dst / "REUSED_FROM.txt").write_text(f"{src.resolve()}\n")
        manifest.data.setdefault("reused", {})[name] = str(src)
        manifest.save()
        log(f"train: {name} reused from {src}")


def training_jobs(proto: Protocol) -> list[tuple[Variant, int]]:
    """The (variant, seed) trainings in the order they are begun: seed-major (all models of
    the first seed first), then by budget group, and within a group the spatial-softmax models
    first. They take about 2.5x as long per epoch as CNN+MLP at the CPU presets, so with
    ``--parallel 2`` the CNN+MLP trainings fill the other lane instead of a spatial-softmax
    training starting alone at the end (results/table1_recon, in the old table order: the
    second seed's spatial-softmax training would have begun alone after four CNN+MLP ones,
    about 25 minutes later than longest-first; it was re-scheduled by hand)."""
    variants = proto.variants()
    groups = list(dict.fromkeys(v.group for v in variants))
    ordered = sorted(
        variants, key=lambda v: (groups.index(v.group), v.encoder != "spatial-softmax")
    )
    return [(v, s) for s in proto.seeds for v in ordered]


def _finished(out: Path, proto: Protocol, job: tuple[Variant, int]) -> bool:
    """Whether a run's training is finished for this protocol: its ``done.json`` exists and
    it was trained for the epochs the protocol asks. A finished run asked for more
    (``--epochs`` raised on the same ``--out``) is not: the train stage resumes its last.pt,
    which with a constant learning rate continues exactly into the longer schedule, and no
    other stage uses it before. Fewer epochs than a finished run's cannot be had from it: an
    error, with nothing changed."""
    run = _r(out, proto, job)
    if not (run / "done.json").exists():
        return False
    asked = expected_config(out, proto, *job)["train"]["epochs"]
    trained_for = json.loads((run / "config.json").read_text())["train"]["epochs"]
    if asked < trained_for:
        raise SystemExit(
            f"reproduce_table1: error: {run}: trained for {trained_for} epochs, the protocol "
            f"asks for {asked}; a finished run cannot be shortened: use another --out, or "
            f"--epochs {trained_for}"
        )
    return asked == trained_for


def stage_train(out: Path, proto: Protocol, manifest: Manifest, budget: Budget) -> list[Path]:
    """Train every (variant, seed) in :func:`training_jobs`'s order, and
    return the finished runs. Once ``budget`` is spent no new (group, seed) is begun (the
    models of one already begun still are); those left are reported and run when the tool is
    started again."""
    jobs = training_jobs(proto)
    if proto.reuse:
        reuse_runs(out, proto, jobs, manifest)
    todo = [j for j in jobs if not _finished(out, proto, j)]
    for job in todo:
        run = _r(out, proto, job)
        if (run / "done.json").exists():
            trained_for = json.loads((run / "config.json").read_text())["train"]["epochs"]
            asked = expected_config(out, proto, *job)["train"]["epochs"]
            log(f"train: {run.name} was trained for {trained_for} epochs; resuming it to {asked}")
    log(f"train: {len(jobs) - len(todo)} of {len(jobs)} trainings done; {len(todo)} to run")
    env = dict(os.environ, OMP_NUM_THREADS=str(proto.threads), MKL_NUM_THREADS=str(proto.threads))
    running: list[tuple[tuple, subprocess.Popen, float]] = []
    # A (group, seed) whose first model has started is finished even past the budget, so a
    # spent budget never leaves a table with some of one seed's models.
    started = {(v.group, s) for v, s in jobs if _r(out, proto, (v, s)).exists()}
    t_stage = time.perf_counter()
    while todo or running:
        while (
            todo
            and len(running) < proto.parallel
            and (budget.left_minutes() > 0 or (todo[0][0].group, todo[0][1]) in started)
        ):
            job = todo.pop(0)
            started.add((job[0].group, job[1]))
            run = _r(out, proto, job)
            run.mkdir(parents=True, exist_ok=True)
            cmd = _train_command(out, proto, *job)
            manifest.command(cmd)
            log(f"train: start {run.name}" + (" (resumed)" if "--resume" in cmd else ""))
            logf = (run / "train.log").open("a")
            proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=logf, stderr=subprocess.STDOUT)
            running.append((job, proc, time.perf_counter()))
        if todo and not running:  # budget spent: leave the rest for the next invocation
            log(f"train: wall budget spent; not started: {[_r(out, proto, j).name for j in todo]}")
            break
        time.sleep(5)
        for item in list(running):
            job, proc, t0 = item
            if proc.poll() is None:
                continue
            running.remove(item)
            run = _r(out, proto, job)
            if proc.returncode != 0:
                for _, other, _ in running:
                    other.terminate()
                raise SystemExit(
                    f"reproduce_table1: error: training {run.name} failed "
                    f"(exit {proc.returncode}); see {run / 'train.log'}"
                )
            history = _history(run)
            info = {
                "seconds": time.perf_counter() - t0,
                "epochs": len(history),
                "last_val": history[-1]["val_loss"] if history else None,
                "best_val": min(r["val_loss"] for r in history) if history else None,
            }
            (run / "done.json").write_text(json.dumps(info, indent=1) + "\n")
            log(f"train: {run.name} done: {info['epochs']} epochs, val {info['last_val']:.4g}")
            short = short_of_tail_average([run], proto)
            if short:  # said now, not after the other trainings, when the eval stage refuses
                log(f"train: warning: {short}")
        if running and int(time.perf_counter() - t_stage) % 60 < 5:
            states = ", ".join(
                training_progress(
                    _r(out, proto, j),
                    expected_config(out, proto, *j)["train"]["epochs"],
                    budget_minutes=(proto.train_minutes or {}).get(j[0].encoder) or 0.0,
                )
                for j, _, _ in running
            )
            log(f"train: {states}")
    manifest.stage("train", time.perf_counter() - t_stage)
    return finished_runs(out, proto)


def finished_runs(out: Path, proto: Protocol) -> list[Path]:
    """Runs with a finished training (:func:`_finished`), in table order (variant-major,
    then seed)."""
    return [_r(out, proto, job) for job in _table_jobs(proto) if _finished(out, proto, job)]


def _table_jobs(proto: Protocol) -> list[tuple[Variant, int]]:
    """Every (variant, seed) of the protocol in table order (variant-major, then seed)."""
    return [(v, s) for v in proto.variants() for s in proto.seeds]


def _report_unfinished(out: Path, proto: Protocol, runs: list[Path]) -> None:
    """Without the train stage the later stages use the finished runs only: say which of
    the protocol's runs are left out and why, and refuse when none is left."""
    for job in _table_jobs(proto):
        run = _r(out, proto, job)
        if run in runs:
            continue
        if (run / "done.json").exists():
            trained_for = json.loads((run / "config.json").read_text())["train"]["epochs"]
            asked = expected_config(out, proto, *job)["train"]["epochs"]
            why = f"trained for {trained_for} epochs, the protocol asks for {asked}"
        else:
            why = "its training is not finished" if run.exists() else "not trained"
        log(f"{run.name} left out: {why}; run --stages train to train it")
    if not runs:
        raise SystemExit(
            f"reproduce_table1: error: {out}: no run is trained for this protocol; "
            "run --stages train first"
        )


def _r(out: Path, proto: Protocol, job) -> Path:
    return out / "runs" / proto.run_name(*job)


def _history(run: Path) -> list[dict]:
    path = run / "log.csv"
    if not path.exists():
        return []
    import csv

    with path.open() as f:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(f)]


def training_progress(run: Path, epochs: int, window: int = 10, budget_minutes: float = 0.0) -> str:
    """``NAME epoch N/EPOCHS`` and, once an epoch is logged, the time left at the median
    seconds per epoch of the newest ``window`` epochs, so that the estimate follows the
    current speed (a resumed process's first epoch includes the encoder's compilation). With a
    wall budget per training (``--train-minutes``, 0 = none) that ends the run sooner, the
    budget's time left instead (the logged epochs' seconds count against it)."""
    history = _history(run)
    line = f"{run.name} epoch {len(history)}/{epochs}"
    if history and len(history) < epochs:
        per_epoch = float(np.median([r["seconds"] for r in history[-window:]]))
        left = (epochs - len(history)) * per_epoch / 60.0
        spent = sum(r["seconds"] for r in history) / 60.0
        if budget_minutes > 0 and budget_minutes - spent < left:
            left = max(budget_minutes - spent, 0.0)
            return line + f" (~{left:.0f} min left of its {budget_minutes:g}-min budget)"
        line += f" (~{left / 60.0:.1f} h left)" if left >= 90 else f" (~{left:.0f} min left)"
    return line


def evaluated_checkpoint(run: Path, proto: Protocol, manifest: Manifest | None = None) -> Path:
    """The checkpoint of ``run`` that the protocol evaluates; for ``average`` it is made
    (``bilateral-average --run RUN --last N``) when the run does not have it yet."""
    if proto.checkpoint != "average":
        return run / f"{proto.checkpoint}.pt"
    from learning.average import run_average
    from learning.checkpoint import CheckpointError

    try:
        path, made = run_average(run, proto.average_last)
    except CheckpointError as exc:
        raise SystemExit(f"reproduce_table1: error: --checkpoint average: {exc}") from None
    if made and manifest is not None:
        manifest.command(["bilateral-average", "--run", run, "--last", proto.average_last])
    return path


def short_of_tail_average(runs: list[Path], proto: Protocol) -> str | None:
    """With ``--checkpoint average``: the runs that kept fewer weights than ``--average-last``
    (a wall budget can end a run after a few kept epochs), all named at once with the largest
    ``--average-last`` every run allows; None when every run has enough."""
    if proto.checkpoint != "average" or not runs:
        return None
    from learning.average import kept_checkpoints

    kept = {run: len(kept_checkpoints(run)) for run in runs}
    short = [f"{run.name} kept {n}" for run, n in kept.items() if 0 < n < proto.average_last]
    if not short:
        return None
    allowed = min(kept.values())
    fix = (
        f"--average-last {allowed} is the most every run allows"
        if allowed
        else "a run without kept weights cannot be averaged"
    )
    return (
        f"--checkpoint average --average-last {proto.average_last}: "
        + ", ".join(short)
        + f" (epoch_NNNN.pt); {fix}"
    )


def stage_eval(out: Path, proto: Protocol, runs: list[Path], manifest: Manifest, progress: bool):
    from learning.evaluate import evaluate
    from sim import GRID_POSITIONS

    short = short_of_tail_average(runs, proto)
    if short:
        raise SystemExit(f"reproduce_table1: error: {short}")
    policies = [evaluated_checkpoint(run, proto, manifest) for run in runs]
    positions = list(proto.eval_positions or GRID_POSITIONS)
    log(
        f"eval: {len(policies)} models x {len(positions)} positions x {proto.eval_trials} "
        f"trials on {proto.workers} processes"
    )
    t0 = time.perf_counter()
    manifest.command(
        [
            "bilateral-eval",
            "--policy",
            *policies,
            "--trials",
            proto.eval_trials,
            "--seed",
            proto.eval_seed,
            "--workers",
            proto.workers,
            "--out",
            out,
            "--resume",
        ]
    )
    report = evaluate(
        policies,
        positions,
        proto.eval_trials,
        out,
        proto.workers,
        proto.eval_seed,
        progress=progress,
        resume=True,
        rollout_names=[run.name for run in runs],
    )
    manifest.stage("eval", time.perf_counter() - t0)
    return report


def stage_select(out: Path, proto: Protocol, runs: list[Path], manifest: Manifest, progress: bool):
    """Closed-loop validation of each model's seeds at the training positions
    (``bilateral-select``): ``OUT/selection/<model>/selection.json`` where a model has two or
    more finished seeds. Never the evaluation's seed (refused on the command line)."""
    from learning.evaluate import evaluate
    from learning.selection import rank_candidates, write_selection

    t0 = time.perf_counter()
    for variant, by_seed in models_with_seeds(proto, runs, "select", "choose"):
        mine = list(by_seed.values())
        seed_of = {run.name: seed for seed, run in by_seed.items()}
        policies = [evaluated_checkpoint(run, proto, manifest) for run in mine]
        where = out / "selection" / variant.name
        log(
            f"select: {variant.name}: {len(mine)} seeds x {len(proto.positions)} training "
            f"positions x {proto.validation_trials} trials, seed {proto.validation_seed}"
        )
        manifest.command(
            ["bilateral-select", "--policy", *policies, "--positions", *proto.positions,
             "--trials", proto.validation_trials, "--seed", proto.validation_seed,
             "--workers", proto.workers, "--out", where, "--resume"]
        )  # fmt: skip
        report = evaluate(
            policies,
            list(proto.positions),
            proto.validation_trials,
            where,
            proto.workers,
            proto.validation_seed,
            progress=progress,
            resume=True,
            rollout_names=[run.name for run in mine],
        )
        seeds = {str(p): seed_of[run.name] for p, run in zip(policies, mine, strict=True)}
        rows = rank_candidates(report, seeds)
        for row in rows:
            row["run"] = Path(row["path"]).parent.name
        write_selection(
            where,
            rows,
            list(proto.positions),
            proto.validation_trials,
            proto.validation_seed,
            selected_run=rows[0]["run"],
        )
        log(f"select: {variant.name}: {rows[0]['run']} ({rows[0]['lifted']}/{rows[0]['rollouts']})")
    manifest.stage("select", time.perf_counter() - t0)


def ensemble_file(out: Path, proto: Protocol, variant: Variant, seeds: list[int]) -> Path:
    """Where the ensemble of ``variant``'s ``seeds`` is written (one file per member list, so
    a later invocation with more finished seeds writes a new one beside it)."""
    return out / "ensembles" / f"{variant.name}-x{len(seeds)}-s{'-'.join(map(str, seeds))}.toml"


def models_with_seeds(proto: Protocol, runs: list[Path], stage: str, what: str) -> list:
    """Per model with two or more finished seeds, ``(variant, {seed: run})`` in seed order;
    a model with fewer is logged as ``stage: <model> has N finished seed(s); nothing to
    <what>`` and left out (the select and ensemble stages work across a model's seeds)."""
    found, finished = [], {run.name: run for run in runs}
    for variant in proto.variants():
        mine = {
            seed: finished[proto.run_name(variant, seed)]
            for seed in proto.seeds
            if proto.run_name(variant, seed) in finished
        }
        if len(mine) < 2:
            log(f"{stage}: {variant.name} has {len(mine)} finished seed(s); nothing to {what}")
            continue
        found.append((variant, mine))
    return found


def stage_ensemble(out: Path, proto: Protocol, runs: list[Path], manifest: Manifest, progress):
    """Per model, the ensemble of all its finished seeds (``OUT/ensembles/<model>-x<K>-s...
    .toml``: the evaluated checkpoint of each seed, the uniform mean of their commands) at the
    table's positions, trials and evaluation seed, so each trial is paired with the members'
    own rows; ``OUT/ensembles/success.*``. The members are every finished seed: none is chosen."""
    from learning.ensemble import ensemble_text
    from learning.evaluate import evaluate
    from sim import GRID_POSITIONS

    t0 = time.perf_counter()
    files, names = [], []
    for variant, by_seed in models_with_seeds(proto, runs, "ensemble", "average"):
        seeds, mine = list(by_seed), list(by_seed.values())
        path = ensemble_file(out, proto, variant, seeds)
        path.parent.mkdir(exist_ok=True)
        members = [evaluated_checkpoint(run, proto, manifest) for run in mine]
        rule = (
            f"the average of the newest {proto.average_last} kept checkpoints"
            if proto.checkpoint == "average"
            else f"{proto.checkpoint}.pt"
        )
        text = ensemble_text(
            path,
            members,
            f"tools/research/reproduce_table1.py stage ensemble: {variant.name}, training seeds "
            f"{', '.join(map(str, seeds))}\n(every finished seed; each member is {rule})",
        )
        if not path.exists() or path.read_text() != text:
            path.write_text(text)  # rollouts of a changed file are redone (resume digest)
        files.append(path)
        names.append(path.stem)
    if not files:
        manifest.stage("ensemble", time.perf_counter() - t0)
        return None
    positions = list(proto.eval_positions or GRID_POSITIONS)
    where = out / "ensembles"
    log(
        f"ensemble: {len(files)} ensembles x {len(positions)} positions x {proto.eval_trials} "
        f"trials on {proto.workers} processes"
    )
    manifest.command(
        ["bilateral-eval", "--policy", *files, "--trials", proto.eval_trials,
         "--seed", proto.eval_seed, "--workers", proto.workers, "--out", where, "--resume"]
    )  # fmt: skip
    report = evaluate(
        files,
        positions,
        proto.eval_trials,
        where,
        proto.workers,
        proto.eval_seed,
        progress=progress,
        resume=True,
        rollout_names=names,
    )
    manifest.stage("ensemble", time.perf_counter() - t0)
    return report


def _ensemble_section(out: Path, proto: Protocol, positions: list, by_run: dict) -> list[str]:
    """The ensembles' rows beside their members' (OUT/ensembles/success.json)."""
    path = out / "ensembles" / "success.json"
    if not path.exists():
        return []
    report = json.loads(path.read_text())
    cols = " | ".join(f"{p:g}" for p in positions)
    lines = [
        "## Ensembles of the training seeds (a separate recipe)",
        "",
        "Each model's finished seeds acting as one policy: at every 50 Hz step each member "
        "gets the same joints and frame and keeps its own LSTM state, and the command is the "
        "uniform mean of their predictions (`learning/ensemble.py`; the files are in "
        "`ensembles/`). Same positions, trials and perturbations as the table above, so each "
        "trial is paired with the members' own. K trainings and K networks at run time: not a "
        "cell of the paper's Table I, which is one network per cell.",
        "",
        f"| model | members | {cols} | total | lowest position | members alone (mean) | "
        "goal (>= 90 %, every position >= 60 %) |",
        "|" + "---|" * (len(positions) + 6),
    ]
    from learning.ensemble import ensemble_members

    for file, model in report["models"].items():
        members = [m.parent.name for m in ensemble_members(path.parent / Path(file).name)]
        rates = _rates(model, positions)
        alone = [100 * by_run[m]["total"] for m in members if m in by_run]
        spread = (
            f"{min(alone):.1f}-{max(alone):.1f} ({np.mean(alone):.1f})"
            if alone
            else "not evaluated"
        )
        met = 100 * model["total"] >= 90.0 and min(rates) >= 60.0
        lines.append(
            f"| {Path(file).stem} | {', '.join(members)} | "
            + " | ".join(f"{v:.0f}" for v in rates)
            + f" | **{100 * model['total']:.1f}** | {min(rates):.0f} | {spread} | "
            + ("met" if met else "missed")
            + " |"
        )
    return lines + ["", "![ensembles per position](ensembles/success.png)", ""]


def _selection_section(out: Path, proto: Protocol, positions: list, by_run: dict) -> list[str]:
    """The seed each model's closed-loop validation chose, and its row of the table."""
    found = sorted((out / "selection").glob("*/selection.json"))
    if not found:
        return []
    lines = [
        "## The seed chosen by closed-loop validation",
        "",
        f"Each model's seeds rolled out at the training positions "
        f"{', '.join(f'{p:g}' for p in proto.positions)} x {proto.validation_trials} trials "
        f"with perturbation seed {proto.validation_seed} (never the evaluation's "
        f"{proto.eval_seed}); the rule: most lifted, then most placed, then the lower seed "
        "(`bilateral-select`, `selection/<model>/`). Positions between the training positions "
        "are unseen by the choice.",
        "",
        "| model | validation lifted per seed | chosen | its success | its lowest position | "
        "mean over seeds |",
        "|---|---|---|---|---|---|",
    ]
    for path in found:
        sel = json.loads(path.read_text())
        ranked = sorted(sel["ranking"], key=lambda r: r["seed"])
        per_seed = ", ".join(f"s{r['seed']} {r['lifted']}/{r['rollouts']}" for r in ranked)
        chosen = by_run.get(sel["selected_run"])
        totals = [100 * by_run[r["run"]]["total"] for r in ranked if r["run"] in by_run]
        if chosen is None:
            cells = "not evaluated | - "
        else:
            cells = f"{100 * chosen['total']:.1f} % | {min(_rates(chosen, positions)):.0f} % "
        mean = f"{np.mean(totals):.1f} %" if totals else "-"
        chosen_run = sel["selected_run"]
        lines.append(f"| {path.parent.name} | {per_seed} | {chosen_run} | {cells}| {mean} |")
    return lines + [""]


def stage_attribution(out: Path, proto: Protocol, runs: list[Path], manifest: Manifest) -> None:
    from learning.attribution import attribution_matrix, plot_matrix
    from learning.runner import policy_from_checkpoint

    t0 = time.perf_counter()
    adir = out / "attribution"
    adir.mkdir(exist_ok=True)
    for run in runs:
        npy = adir / f"{run.name}.npy"
        if not npy.exists():
            policy, _ = policy_from_checkpoint(evaluated_checkpoint(run, proto))
            rollouts = sorted((out / "rollouts" / run.name).glob("*.npz"))
            log(f"attribution: {run.name} over {len(rollouts)} rollouts")
            matrix = attribution_matrix(policy, rollouts, progress=False)
            np.save(npy, matrix)
            mask = "".join("1" if k else "0" for k in policy.cfg.mask())
            plot_matrix(
                matrix,
                policy.cfg.lstm_layers,
                adir / f"{run.name}.png",
                f"{run.name}: {policy.cfg.encoder}, image input mask {mask} "
                f"({len(rollouts)} rollouts)",
            )
    manifest.stage("attribution", time.perf_counter() - t0)


def image_shares(out: Path) -> dict[str, float]:
    """Per run: the mean over outputs of the largest image-feature attribution."""
    return {
        p.stem: float(np.load(p)[:, 24:56].max(axis=1).mean())
        for p in (out / "attribution").glob("*.npy")
    }


# ------------------------------------------------------------------------------ report
def positional_response(features: np.ndarray, window=(100, 150)) -> float:
    """Mean follower theta_0 (base yaw, rad) over 50 Hz steps ``window`` (2-3 s: the approach
    above the object). A policy that ignores the image gives the same value at every position."""
    a, b = window
    return float(np.mean(features[a:b, 0]))


def response_slope(values: dict[float, list[float]]) -> float:
    """Least-squares slope of theta_0 against object position [rad per grid unit]."""
    xs = np.array([p for p, vs in values.items() for _ in vs])
    ys = np.array([v for vs in values.values() for v in vs])
    return float(np.polyfit(xs, ys, 1)[0]) if len(set(xs)) > 1 else float("nan")


def demonstration_slope(data: Path) -> float:
    from bilateral.storage import list_episodes, read_episode
    from learning.dataset import BuilderConfig, episode_sequences

    values: dict[float, list[float]] = {}
    for path in list_episodes(data / "episodes"):
        ep = read_episode(path)
        (x, *_), *_ = episode_sequences(ep, BuilderConfig(offsets=(0,)))
        values.setdefault(float(ep.attrs["object_position"]), []).append(positional_response(x))
    return response_slope(values)


def write_report(out: Path, proto: Protocol, runs: list[Path], manifest: Manifest):
    t0 = time.perf_counter()
    report = json.loads((out / "success.json").read_text())
    by_run = {Path(path).parent.name: model for path, model in report["models"].items()}
    runs = [run for run in runs if run.name in by_run]
    _loss_figure(out / "loss.png", runs)
    summary = json.loads((proto.data_dir(out) / "summary.json").read_text())
    title = (
        "Table I reproduced in simulation"
        if proto.study == "table1"
        else ("The paper's open questions, answered with the Table I protocol")
    )
    lines = [
        f"# {title}",
        "",
        f"Generated {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())} by "
        f"`tools/research/reproduce_table1.py --study {proto.study}` (commit `{git_commit()}`); every "
        "command, setting and stage time is in `manifest.json`.",
        "",
        f"Protocol: {summary['total']['episodes']} teleoperated demonstrations at positions "
        f"{', '.join(f'{p:g}' for p in proto.positions)} "
        f"({proto.per_position - proto.val_per_position} training + "
        f"{proto.val_per_position} validation each; {summary['total']['lifted']} "
        "lifted"
        + (
            f"; the operator passes the end of {', '.join(proto.flow_through)} without stopping"
            if proto.flow_through
            else ""
        )
        + (
            f"; {summary.get('operator', {}).get('detoured', 0)} of them approach past a decoy "
            f"beside the object first (detour probability {proto.detour_probability:g})"
            if proto.detour_probability
            else ""
        )
        + f"); preset `{proto.preset}`; training seeds {list(proto.seeds)}; the "
        + (
            f"average of the weights of each run's newest {proto.average_last} kept "
            "checkpoints (`bilateral-average`; the rule fixed before evaluating); "
            if proto.checkpoint == "average"
            else f"`{proto.checkpoint}` checkpoint of each run (fixed before evaluating); "
        )
        + f"{len(report['positions'])} positions x {proto.eval_trials} trials with the same "
        f"seeded perturbations for every model (evaluation seed {proto.eval_seed}). Success = "
        "the object lifted (paper, Task design).",
        "",
    ]
    if proto.study == "table1":
        lines += _table1_section(proto, report["positions"], by_run)
    else:
        lines += _questions_section(out, proto, report["positions"], by_run)
    lines += _selection_section(out, proto, report["positions"], by_run)
    lines += _ensemble_section(out, proto, report["positions"], by_run)
    lines += ["![success per position](success.png)", ""]
    lines += _diagnostics_section(out, proto, runs, by_run)
    (out / "report.md").write_text("\n".join(lines) + "\n")
    _copy_models(out, proto, runs)
    manifest.stage("report", time.perf_counter() - t0)


def _rates(model: dict, positions: list) -> list[float]:
    return [100 * model["positions"][f"{p:g}"]["success_rate"] for p in positions]


def _table1_section(proto: Protocol, positions: list, by_run: dict) -> list[str]:
    head = "| model | each layer input | source | " + " | ".join(f"{p:g}" for p in positions)
    lines = [
        "## Success rate [%]",
        "",
        head + " | total |",
        "|" + "---|" * (len(positions) + 4),
    ]
    totals = {}
    grid = [float(p) for p in PAPER_POSITIONS]
    for variant in proto.variants():
        encoder, each = variant.encoder, variant.each
        label = (ENCODER_LABEL[encoder], "w/" if each else "w/o")
        paper = PAPER_TABLE[(encoder, each)]
        lines.append(
            f"| {label[0]} | {label[1]} | paper | "
            + " | ".join(f"{paper[grid.index(p)]:g}" if p in grid else "-" for p in positions)
            + f" | {paper[-1]:.1f} |"
        )
        rates = []
        for seed in proto.seeds:
            model = by_run.get(proto.run_name(variant, seed))
            if model is None:
                lines.append(f"| {label[0]} | {label[1]} | ours, seed {seed} | not run |")
                continue
            row = _rates(model, positions)
            rates.append(row + [100 * model["total"]])
            lines.append(
                f"| {label[0]} | {label[1]} | ours, seed {seed} | "
                + " | ".join(f"{v:.0f}" for v in row)
                + f" | {100 * model['total']:.1f} |"
            )
        if len(rates) > 1:
            mean = np.mean(rates, axis=0)
            lines.append(
                f"| {label[0]} | {label[1]} | **ours, mean of {len(rates)} seeds** | "
                + " | ".join(f"{v:.0f}" for v in mean[:-1])
                + f" | **{mean[-1]:.1f}** |"
            )
        if rates:
            totals[variant.label] = [r[-1] for r in rates]
    lines += ["", _spread_line(totals), ""]
    return lines


def _spread_line(totals: dict[str, list[float]]) -> str:
    return "Spread over training seeds (total success, %): " + "; ".join(
        f"{label}: "
        + ", ".join(f"{v:.1f}" for v in vals)
        + (f" (range {max(vals) - min(vals):.1f})" if len(vals) > 1 else " (one seed)")
        for label, vals in totals.items()
    )


#: The open questions' tables: title and the variants in each (the baselines first).
QUESTIONS = (
    (
        "layers",
        "Which layers need the image?",
        ("mlp-wo", "mlp-output", "mlp-first-output", "mlp-first-half", "mlp-second-half", "mlp-w"),
    ),
    (
        "clip",
        "Does random temporal clipping help?",
        ("mlp-wo", "mlp-wo-clip", "mlp-w", "mlp-w-clip"),
    ),
    (
        "shift",
        "Does image-shift augmentation help?",
        ("mlp-wo", "mlp-wo-shift", "mlp-w", "mlp-w-shift"),
    ),
    (
        "noise",
        "Does the input noise matter (raw units vs after normalisation; its size)?",
        ("mlp-wo", "mlp-w", "mlp-w-noise-norm", "mlp-w-noise-x2", "mlp-w-noise-x3"),
    ),
    (
        "first-frame",
        "Does the policy need the live image, or only where the object is (the first frame)?",
        ("mlp-wo", "mlp-wo-first-frame", "mlp-w", "mlp-w-first-frame"),
    ),
    (
        "future",
        "Does a target 0.2-2 s ahead (beside the next step) make the policy read the object?",
        (
            "mlp-wo",
            "mlp-w",
            "mlp-w-future",
            "mlp-second-half",
            "mlp-second-half-future",
            "ss-wo",
            "ss-w",
            "ss-w-future",
        ),
    ),
    (
        "combined",
        "Do the levers add up? (judged at a fresh evaluation seed: results/combined)",
        (
            "mlp-w",
            "mlp-w-noise-x2",
            "mlp-w-future",
            "mlp-w-noise-x2-future",
            "mlp-second-half",
            "mlp-second-half-noise-x2",
        ),
    ),
    (
        "ss-layers",
        "Does the second-half mask carry over to CNN+spatial softmax?",
        ("ss-wo", "ss-w", "ss-second-half"),
    ),
    (
        "length",
        "Does CNN+spatial softmax need the CNN+MLP's 300 epochs (not its 55-minute budget)?",
        ("ss-wo", "ss-w", "ss-wo-300", "ss-w-300"),
    ),
)


def _shown_questions(selected: set[str]) -> list[tuple[str, tuple[str, ...]]]:
    """The questions (title, models) a report of the ``selected`` models shows: those whose
    models are all selected (results/combined selects one question's six); when there is none,
    every question with a selected model, with those models only."""
    whole = [(title, names) for _, title, names in QUESTIONS if set(names) <= selected]
    if whole:
        return whole
    parts = [(title, tuple(n for n in names if n in selected)) for _, title, names in QUESTIONS]
    return [(title, names) for title, names in parts if names]


def _questions_section(out: Path, proto: Protocol, positions: list, by_run: dict) -> list[str]:
    variants = {v.name: v for v in STUDIES[proto.study]}
    lines = []
    for title, names in _shown_questions({v.name for v in proto.variants()}):
        lines += [
            f"## {title}",
            "",
            "| model | image input mask (LSTM layers, output) | seed | "
            + " | ".join(f"{p:g}" for p in positions)
            + " | total |",
            "|" + "---|" * (len(positions) + 4),
        ]
        totals = {}
        for name in names:
            variant = variants[name]
            mask = _variant_mask(out, proto, variant)
            extra = ", ".join(f"{k} {v}" for k, v in variant.train)
            label = variant.label + (f" ({extra})" if extra else "")
            rates = []
            for seed in proto.seeds:
                model = by_run.get(proto.run_name(variant, seed))
                if model is None:
                    lines.append(f"| {label} | {mask} | {seed} | not run |")
                    continue
                rates.append(100 * model["total"])
                lines.append(
                    f"| {label} | {mask} | {seed} | "
                    + " | ".join(f"{v:.0f}" for v in _rates(model, positions))
                    + f" | {100 * model['total']:.1f} |"
                )
            if len(rates) > 1:
                lines.append(f"| {label} | {mask} | mean | | **{np.mean(rates):.1f}** |")
            if rates:
                totals[label] = rates
        lines += [""]
        if any(len(v) > 1 for v in totals.values()):
            lines += [_spread_line(totals), ""]
    return lines


def _variant_mask(out: Path, proto: Protocol, variant: Variant) -> str:
    from learning.config import Config

    config = Config.from_dict(expected_config(out, proto, variant, proto.seeds[0]))
    return "".join("1" if f else "0" for f in config.model.mask())


def _diagnostics_section(out: Path, proto: Protocol, runs: list[Path], by_run: dict) -> list:
    from controllers.safety import COMMAND_JUMP

    shares = image_shares(out)
    demo_slope = demonstration_slope(proto.data_dir(out))
    lines = [
        "## Does the policy use the image? Diagnostics per run",
        "",
        "`theta_0 slope`: least-squares slope of the follower's base yaw during the approach "
        "(mean over 2-3 s) against the object position, over all rollouts. The demonstrations' "
        f"slope is **{demo_slope:.3f} rad per grid unit**; a policy that ignores the image and "
        "repeats one motion has slope 0. `image attribution`: mean over outputs of the largest "
        "image-feature entry of the row-normalised attribution matrix (1 = the image feature "
        "is the row's largest input). `guard (jump)`: command-jump interventions of the "
        "command guard per rollout, in failed / successful rollouts.",
        "",
        "| run | epochs | best val | last val | theta_0 slope | image attribution | "
        "guard (jump) failed / ok | success |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for run in runs:
        model = by_run[run.name]
        history = _history(run)
        values: dict[float, list[float]] = {}
        jumps = {True: [], False: []}
        for row in model["rollouts"]:
            feats = np.load(out / "rollouts" / run.name / row["rollout"])["features"]
            values.setdefault(row["position"], []).append(positional_response(feats))
            jumps[bool(row["lifted"])].append(row["guard_events"].get(COMMAND_JUMP, 0))
        slope = response_slope(values)
        jf = f"{np.mean(jumps[False]):.1f}" if jumps[False] else "-"
        jo = f"{np.mean(jumps[True]):.1f}" if jumps[True] else "-"
        lines.append(
            f"| {run.name} | {len(history)} | {min(r['val_loss'] for r in history):.4g} | "
            f"{history[-1]['val_loss']:.4g} | {slope:.3f} | "
            f"{shares.get(run.name, float('nan')):.2f}"
            f" | {jf} / {jo} | {100 * model['total']:.1f} % |"
        )
    lines += ["", f"## Attribution matrices (seed {proto.seeds[0]})", ""]
    for variant in proto.variants():
        name = proto.run_name(variant, proto.seeds[0])
        if not (out / "attribution" / f"{name}.png").exists():
            continue
        lines += [
            f"**{variant.label}** (`{name}`)",
            "",
            f"![attribution {name}](attribution/{name}.png)",
            "",
        ]
    lines += ["## Loss curves", "", "![loss curves](loss.png)", ""]
    analysis = out / "analysis.md"
    if analysis.exists():
        lines += [analysis.read_text().strip(), ""]
    lines += _wall_time_lines(json.loads((out / "manifest.json").read_text()))
    return lines


def _wall_time_lines(manifest: dict) -> list[str]:
    """The stage times of the folder, summed over its invocations, with a column per
    invocation that recorded its own (``stage_seconds``; older manifests have only the sum)."""
    stages = manifest["stages"]
    invocations = manifest.get("invocations", [])
    several = len(invocations) > 1
    columns = [
        (i, inv) for i, inv in enumerate(invocations, 1) if several and "stage_seconds" in inv
    ]
    header = "| stage | all invocations |" if several else "| stage | minutes |"
    rule = "|---|---|"
    for i, inv in columns:
        header += f" invocation {i} ({inv['started']}) |"
        rule += "---|"

    def cells(name: str | None) -> str:
        row = ""
        for _, inv in columns:
            own = inv["stage_seconds"]
            seconds = sum(own.values()) if name is None else own.get(name)
            row += " - |" if seconds is None else f" {seconds / 60:.1f} |"
        return row

    lines = ["## Wall time per stage", ""]
    if several:
        lines += [
            f"In minutes. The folder was run by {len(invocations)} invocations of the tool"
            " (`manifest.json`'s `invocations`): the first column sums them; an invocation"
            " that records its own stage times (`stage_seconds`) has a column of its own.",
            "",
        ]
    lines += [header, rule]
    lines += [f"| {k} | {v['seconds'] / 60:.1f} |{cells(k)}" for k, v in stages.items()]
    total = sum(v["seconds"] for v in stages.values()) / 60
    lines += [f"| total | {total:.1f} |{cells(None)}", ""]
    return lines


def _loss_figure(path: Path, runs: list[Path]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    for run in runs:
        history = _history(run)
        if not history:
            continue
        ax = axes[0 if run.name.startswith("mlp") else 1]
        style = "-" if "-w-" in run.name else "--"
        ax.semilogy([r["val_loss"] for r in history], style, label=run.name)
    for ax, title in zip(axes, ("CNN + MLP", "CNN + spatial softmax"), strict=True):
        ax.set_title(f"{title}: validation MSE")
        ax.set_xlabel("epoch")
        ax.grid(True, alpha=0.3)
        if ax.lines:
            ax.legend(fontsize=7)
    axes[0].set_ylabel("MSE (denormalised, joint 2 excluded)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _copy_models(out: Path, proto: Protocol, runs: list[Path]) -> None:
    """Weights-only copies of the evaluated checkpoints, when small enough to commit."""
    import torch

    from learning.checkpoint import load_checkpoint

    models = out / "models"
    models.mkdir(exist_ok=True)
    for run in runs:
        dst = models / f"{run.name}.pt"
        if dst.exists():
            continue
        state = load_checkpoint(evaluated_checkpoint(run, proto))
        state["optimizer"] = None
        tmp = dst.with_suffix(".tmp")
        torch.save(state, tmp)
        if tmp.stat().st_size > MAX_COMMITTED_MB * 1e6:
            tmp.unlink()
            log(f"report: {run.name} checkpoint is over {MAX_COMMITTED_MB:g} MB; not copied")
        else:
            tmp.replace(dst)
    _copy_ensembles(out, models)


def _copy_ensembles(out: Path, models: Path) -> None:
    """Each evaluated ensemble file again under ``models/``, naming the copied checkpoints,
    so ``bilateral-eval --policy models/<ensemble>.toml`` re-runs it from the committed files."""
    from learning.ensemble import ensemble_members, ensemble_text

    for file in sorted((out / "ensembles").glob("*.toml")):
        copies = [models / f"{m.parent.name}.pt" for m in ensemble_members(file)]
        if not all(c.exists() for c in copies):
            log(f"report: {file.name}: a member checkpoint is not under models/; not copied")
            continue
        dst = models / file.name
        dst.write_text(
            ensemble_text(dst, copies, f"{file.name} of ensembles/, members from models/")
        )


# --------------------------------------------------------------------------------- CLI
#: Committed protocol recipes, ``--recipe NAME`` = ``RECIPES_DIR/NAME.toml``.
RECIPES_DIR = ROOT / "tools" / "research" / "recipes"
ENCODERS = ("mlp", "spatial-softmax")


class RecipeError(ValueError):
    """A recipe file that cannot be used; the message names the file and the field."""


def recipe_path(spec: str) -> Path:
    """The file of ``--recipe SPEC``: a path to a TOML file, or the name of one in
    RECIPES_DIR."""
    path = Path(spec)
    if path.is_file():
        return path
    named = RECIPES_DIR / f"{spec}.toml"
    if named.is_file():
        return named
    names = sorted(p.stem for p in RECIPES_DIR.glob("*.toml"))
    raise RecipeError(
        f"--recipe {spec}: no such file, and no recipe of that name in {RECIPES_DIR} "
        f"(recipes: {' '.join(names) or 'none'})"
    )


#: The recipe's fields; each sets the flag of its name (``average_last``: ``--average-last``).
RECIPE_FIELDS = (
    "flow_through",
    "detour_probability",
    "config",
    "checkpoint",
    "average_last",
    "seeds",
    "epochs",
    "train_minutes",
)

TEXT_RECIPE_FIELDS = ("flow_through", "config", "checkpoint")  # the rest are numbers


class _RecipeParser(argparse.ArgumentParser):
    """This tool's parser, raising instead of exiting: it reads a recipe's values."""

    def error(self, message: str):
        raise RecipeError(message)


def load_recipe(path: Path) -> list[str]:
    """A recipe file as this tool's flags (tokens to place before the command line's, so
    that a flag given there still overrides its recipe), each value checked by the flag's
    own parser and :func:`_check_flags`. Fields (all optional; RECIPE_FIELDS): flow_through
    (list of segments), detour_probability, config (a per-model TOML relative to the recipe
    file, for every model or a table naming both encoders), checkpoint, average_last, seeds,
    epochs and train_minutes (each a number for every model or a table naming both encoders,
    ``mlp`` and ``spatial-softmax``; epochs 0 = the preset's, minutes 0 = no limit)."""
    import tomllib

    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise RecipeError(f"{path}: not valid TOML ({exc})") from None
    parser = _build_parser(_RecipeParser)
    tokens: list[str] = []
    for key, value in data.items():
        if key not in RECIPE_FIELDS:
            raise RecipeError(
                f"{path}: unknown field {key!r}; a recipe sets {', '.join(RECIPE_FIELDS)}"
            )
        values = value if isinstance(value, list) else [value]
        if key in ("epochs", "train_minutes", "config"):
            if isinstance(value, dict):
                if set(value) != set(ENCODERS):  # both named: a default left implicit misleads
                    raise RecipeError(
                        f"{path}: {key} = {value!r}: expected "
                        f"{'a file name' if key == 'config' else 'a number'} or a table with "
                        f"the keys {' and '.join(ENCODERS)}"
                    )
                values = [value[e] for e in ENCODERS]
            elif key in ("train_minutes", "config"):
                values = [value, value]
        if key not in TEXT_RECIPE_FIELDS and any(isinstance(v, str) for v in values):
            # a quoted number would pass the flag's parser; in TOML it is a typing slip
            raise RecipeError(f"{path}: {key} = {value!r}: expected numbers, not strings")
        if key == "config":
            if not all(isinstance(v, str) for v in values):
                raise RecipeError(f"{path}: config = {value!r}: expected TOML file names")
            values = [path.parent / v for v in values]
        if key == "flow_through" and value == []:
            continue  # none: the flag's default (it takes one segment or more)
        flag = ["--" + key.replace("_", "-"), *(str(v) for v in values)]
        try:  # the flag's own parser and checks, so the recipe cannot pass what they refuse
            problem = _check_flags(parser.parse_args(["--out", str(path.parent), *flag]))
        except RecipeError as exc:
            problem = str(exc)
        if problem:
            raise RecipeError(f"{path}: {key} = {value!r}: {problem}")
        tokens += flag
    return tokens


def _check_flags(args: argparse.Namespace) -> str | None:
    """What is wrong with flags that parsed (ranges, combinations, files), or None; the same
    checks for the command line and a recipe."""
    if args.epochs is not None and (len(args.epochs) not in (1, 2) or min(args.epochs) < 0):
        return (
            "--epochs takes one number >= 0 (every model) or two (CNN+MLP, spatial softmax), "
            f"got {' '.join(map(str, args.epochs))}"
        )
    if args.train_minutes is not None and min(args.train_minutes) < 0:
        return f"--train-minutes must be >= 0 (0: no limit), got {args.train_minutes}"
    if args.trials < 1 or args.workers < 1 or args.parallel < 1 or args.threads < 1:
        return "--trials, --workers, --parallel and --threads must be >= 1"
    if args.average_last < 1:
        return f"--average-last must be >= 1, got {args.average_last}"
    if args.validation_trials < 1:
        return "--validation-trials must be >= 1"
    if args.validation_seed is not None and args.validation_seed == args.eval_seed:
        return (
            f"--validation-seed {args.validation_seed} is the evaluation's seed: the choice "
            "would see the rollouts it is judged by; pick another (e.g. 1000)"
        )
    if not 0.0 <= args.detour_probability <= 1.0:
        return f"--detour-probability must be in [0, 1], got {args.detour_probability}"
    if args.per_position is not None and args.per_position < 2:
        return "--per-position must be >= 2 (one validation demonstration per position)"
    if args.config is not None:
        if len(args.config) not in (1, 2):
            return (
                "--config takes one TOML (every model) or two (CNN+MLP, spatial softmax), "
                f"got {len(args.config)}"
            )
        for toml in args.config:
            if not toml.is_file():
                return f"--config {toml}: no such file"
    return None


def _build_parser(cls: type[argparse.ArgumentParser] = argparse.ArgumentParser):
    """The command line's parser (of class ``cls``; a recipe's values go through it too)."""
    from bilateral.collect import add_detour_argument, add_flow_through_argument
    from learning.config import PRESETS

    parser = cls(
        prog="reproduce_table1",
        description="The paper's Table I protocol end to end (collect, train 4 models x seeds, "
        "evaluate 11 x 5, attribution, report); resumable.",
    )
    parser.add_argument("--out", type=Path, required=True, help="experiment directory")
    recipes = " ".join(sorted(p.stem for p in RECIPES_DIR.glob("*.toml")))
    parser.add_argument(
        "--recipe",
        metavar="NAME|FILE",
        help="take the protocol's settings from a recipe (a TOML file, or the name of one in "
        f"tools/research/recipes: {recipes}); a flag given as well overrides the recipe's value. "
        "recon_800 is the project's recipe (README: Where the goal stands): flowing "
        "demonstrations, reconstruction loss, gradient clip, float32 encoder, the tail "
        "average, CNN+MLP 600 epochs with a 64-wide LSTM and CNN+spatial softmax 800 with the "
        "preset's 96, no wall budget",
    )
    parser.add_argument(
        "--study",
        choices=tuple(STUDIES),
        default="table1",
        help="the models: table1 (the paper's four, default) or open-questions (image input "
        "at some layers only, random temporal clipping, image shift, input-noise space and "
        "scale, the first frame held; CNN+MLP, "
        "plus the second-half mask and 300 epochs on CNN+spatial softmax)",
    )
    parser.add_argument(
        "--variants",
        nargs="+",
        metavar="NAME",
        help="only these models of the study (default all; names as in OUT/runs without -s<seed>: "
        + "; ".join(f"{k}: {' '.join(v.name for v in vs)}" for k, vs in STUDIES.items())
        + ")",
    )
    parser.add_argument(
        "--data",
        type=Path,
        help="use the demonstrations of this directory (with summary.json; e.g. "
        "results/table1/data) instead of collecting OUT/data",
    )
    parser.add_argument(
        "--reuse",
        type=Path,
        help="experiment directory whose finished runs of the same name, configuration and "
        "dataset are copied instead of retrained (e.g. results/table1 for the open questions' "
        "w/ and w/o rows)",
    )
    parser.add_argument(
        "--preset",
        choices=PRESETS,
        default="table1",
        help="model/training sizes: table1 (CPU reproduction, default) or paper (GPU)",
    )
    parser.add_argument(
        "--config",
        type=Path,
        nargs="+",
        metavar="FILE",
        help="TOML overriding the preset: one for every model, or two for CNN+MLP and CNN+spatial "
        "softmax (default: the preset's own settings)",
    )
    parser.add_argument(
        "--seeds", type=int, nargs="+", default=[0, 1], help="training seeds (default 0 1)"
    )
    parser.add_argument(
        "--epochs",
        type=int,
        nargs="+",
        metavar="N",
        help="epochs per training: one number for every model, or two for CNN+MLP and "
        "CNN+spatial softmax (default: the preset's; 0 = the preset's); raised on an --out "
        "whose runs are finished, they are resumed from their last.pt to it (the evaluation "
        "then reports the longer schedule)",
    )
    parser.add_argument(
        "--train-minutes",
        type=float,
        nargs=2,
        metavar=("MLP", "SS"),
        help="wall budget per training [min] for CNN+MLP and CNN+spatial softmax "
        "(default 0 55 for table1, as in results/table1; no limit for paper); 0 = no limit",
    )
    parser.add_argument(
        "--checkpoint",
        choices=("last", "best", "average"),
        default="last",
        help="checkpoint of each run to evaluate, fixed before evaluating: last (default), "
        "best (validation MSE) or average (the weights of the newest --average-last kept "
        "checkpoints averaged, bilateral-average; needs [train] keep_every > 0 in --config)",
    )
    parser.add_argument(
        "--average-last",
        type=int,
        default=5,
        metavar="N",
        help="with --checkpoint average: how many kept checkpoints (default 5)",
    )
    parser.add_argument("--trials", type=int, default=5, help="trials per position (default 5)")
    small = parser.add_argument_group(
        "smaller runs (departing from the paper's protocol; for tests and quick looks)"
    )
    small.add_argument(
        "--positions", type=float, nargs="+", help="demonstration positions (default 0 1 2 3 4)"
    )
    small.add_argument(
        "--per-position",
        type=int,
        help="demonstrations per position, one of them validation (default 5)",
    )
    small.add_argument(
        "--eval-positions", type=float, nargs="+", help="evaluation positions (default the 11)"
    )
    parser.add_argument("--eval-seed", type=int, default=0, help="base seed of the perturbations")
    parser.add_argument(
        "--validation-seed",
        type=int,
        help="choose among each model's training seeds by closed-loop validation at the "
        "training positions with this perturbation seed (stage select, bilateral-select; "
        "e.g. 1000; must differ from --eval-seed; default: no selection, as in the paper)",
    )
    parser.add_argument(
        "--ensemble",
        action="store_true",
        help="also evaluate, per model, the ensemble of all its finished seeds (stage "
        "ensemble, learning/ensemble.py: the uniform mean of their commands, each member with "
        "its own LSTM state) at the same positions, trials and --eval-seed; written to "
        "OUT/ensembles/ and reported as a separate recipe, not as a Table I cell",
    )
    parser.add_argument(
        "--validation-trials",
        type=int,
        default=5,
        help="validation trials per training position (default 5)",
    )
    add_flow_through_argument(
        parser,
        "collect demonstrations whose operator passes the end of these segments without "
        "stopping (bilateral-collect --flow-through; default none, the paper-protocol runs; "
        "'approach': no rest above the object before the descent); --data must match",
    )
    add_detour_argument(parser)
    parser.add_argument("--workers", type=int, default=2, help="evaluation processes")
    parser.add_argument("--parallel", type=int, default=2, help="trainings at a time")
    parser.add_argument("--threads", type=int, default=1, help="torch threads per training")
    parser.add_argument(
        "--budget-minutes",
        type=float,
        help="wall budget of this invocation: after it no new training seed is begun (the "
        "models of a seed already begun are finished) and no new stage starts; run again to "
        "resume",
    )
    parser.add_argument(
        "--stages",
        nargs="+",
        choices=("collect", "train", "select", "eval", "ensemble", "attribution", "report"),
        default=["collect", "train", "select", "eval", "ensemble", "attribution", "report"],
        help="stages to run (default all, in order; select only with --validation-seed, "
        "ensemble only with --ensemble)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    return parser


def parse(argv: list[str] | None = None) -> tuple[argparse.Namespace, Protocol]:
    """The command line (and its ``--recipe``) as flags and the Protocol they ask for; a bad
    flag or recipe exits with status 2 and a message naming it."""
    parser = _build_parser()
    # A recipe's flags go before the command line's, so that a flag given there wins.
    pre = argparse.ArgumentParser(add_help=False)
    pre.add_argument("--recipe")
    known, _ = pre.parse_known_args(argv)
    recipe_file, recipe_flags = None, []
    if known.recipe is not None:
        try:
            recipe_file = recipe_path(known.recipe).resolve()
            recipe_flags = load_recipe(recipe_file)
        except (RecipeError, OSError) as exc:
            parser.exit(2, f"reproduce_table1: error: {exc}\n")
    args = parser.parse_args([*recipe_flags, *(sys.argv[1:] if argv is None else argv)])
    problem = _check_flags(args)
    if problem:
        parser.error(problem)
    from sim.scene import PositionError, grid_to_xy

    try:
        for p in (args.positions or []) + (args.eval_positions or []):
            grid_to_xy(p)
    except PositionError as exc:
        parser.error(str(exc))
    names = {v.name for v in STUDIES[args.study]}
    if args.variants and not set(args.variants) <= names:
        parser.error(
            f"--variants: {sorted(set(args.variants) - names)} not in study {args.study} "
            f"({' '.join(sorted(names))})"
        )
    if args.data is not None and not (args.data / "summary.json").is_file():
        parser.exit(2, f"reproduce_table1: error: --data {args.data}: no summary.json there\n")
    if args.reuse is not None and not (args.reuse / "manifest.json").is_file():
        parser.exit(2, f"reproduce_table1: error: --reuse {args.reuse}: no manifest.json there\n")
    minutes = None
    if args.train_minutes is not None:
        minutes = {
            "mlp": args.train_minutes[0] or None,
            "spatial-softmax": args.train_minutes[1] or None,
        }
    elif args.preset != "table1":
        minutes = {}
    proto = Protocol(
        study=args.study,
        only=tuple(args.variants) if args.variants else None,
        data=str(args.data.resolve()) if args.data else None,
        reuse=str(args.reuse.resolve()) if args.reuse else None,
        preset=args.preset,
        seeds=tuple(args.seeds),
        epochs=dict(zip(ENCODERS, [e or None for e in (args.epochs * 2)[:2]], strict=True))
        if args.epochs
        else {},
        recipe=str(recipe_file) if recipe_file else None,
        config=dict(zip(ENCODERS, [str(c.resolve()) for c in (args.config * 2)[:2]], strict=True))
        if args.config
        else {},
        checkpoint=args.checkpoint,
        average_last=args.average_last,
        eval_positions=tuple(args.eval_positions) if args.eval_positions else None,
        eval_trials=args.trials,
        eval_seed=args.eval_seed,
        validation_seed=args.validation_seed,
        validation_trials=args.validation_trials,
        ensemble=args.ensemble,
        flow_through=tuple(args.flow_through),
        detour_probability=args.detour_probability,
        workers=args.workers,
        parallel=args.parallel,
        threads=args.threads,
    )
    if minutes is not None:
        proto.train_minutes = minutes
    if args.positions:
        proto.positions = tuple(args.positions)
    if args.per_position:
        proto.per_position = args.per_position
    return args, proto


def main(argv: list[str] | None = None) -> int:
    args, proto = parse(argv)
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    lock = out / ".lock"
    if lock.exists():
        try:
            other = int(lock.read_text())
            os.kill(other, 0)
        except (ValueError, ProcessLookupError, PermissionError):
            other = None
        if other is not None:
            print(f"reproduce_table1: error: {out} is in use by process {other}", file=sys.stderr)
            return 2
    lock.write_text(str(os.getpid()))
    try:
        return _run(args, proto, out)
    except SystemExit as exc:
        if not isinstance(exc.code, str):
            raise
        print(exc.code, file=sys.stderr)  # the stages' input errors: exit 2, as for flags
        return 2
    finally:
        lock.unlink(missing_ok=True)


def _run(args, proto: Protocol, out: Path) -> int:
    manifest = Manifest(out / "manifest.json", proto)
    budget = Budget(args.budget_minutes)
    # Collecting alone needs no runs (and is not refused for runs longer than asked).
    runs = finished_runs(out, proto) if set(args.stages) - {"collect"} else []
    if proto.checkpoint == "average" and {"train", "eval"} & set(args.stages):
        for variant in proto.variants():  # before hours of training without kept weights
            if not expected_config(out, proto, variant, proto.seeds[0])["train"]["keep_every"]:
                raise SystemExit(
                    f"reproduce_table1: error: --checkpoint average: {variant.name} keeps no "
                    "checkpoints; set [train] keep_every > 0 in --config"
                )
    try:
        if "collect" in args.stages:
            budget.check("collect")
            summary = stage_collect(out, proto, manifest, not args.no_progress)
            manifest.data["dataset"] = summary
            manifest.save()
        if "train" in args.stages:
            runs = stage_train(out, proto, manifest, budget)
        elif {"select", "eval", "ensemble", "attribution", "report"} & set(args.stages):
            _report_unfinished(out, proto, runs)
        if "select" in args.stages and proto.validation_seed is not None:
            budget.check("select")
            stage_select(out, proto, runs, manifest, not args.no_progress)
        if "eval" in args.stages:
            budget.check("eval")
            stage_eval(out, proto, runs, manifest, not args.no_progress)
        if "ensemble" in args.stages and proto.ensemble:
            budget.check("ensemble")
            stage_ensemble(out, proto, runs, manifest, not args.no_progress)
        if "attribution" in args.stages:
            budget.check("attribution")
            stage_attribution(out, proto, runs, manifest)
        if "report" in args.stages:
            write_report(out, proto, runs, manifest)
            log(f"report: {out / 'report.md'}")
    except BudgetSpent as exc:
        log(f"wall budget spent before stage {exc}; run the same command again to resume")
        return 3
    except KeyboardInterrupt:
        log("interrupted; run the same command again to resume")
        return 130
    print((out / "success.md").read_text() if (out / "success.md").exists() else "")
    return 0


if __name__ == "__main__":
    sys.exit(main())
