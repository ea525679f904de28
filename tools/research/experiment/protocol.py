"""What one experiment runs: the Protocol, every setting of a run, saved in its manifest."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from tools.research.experiment import ExperimentError  # noqa: F401  (re-exported)
from tools.research.experiment.studies import STUDIES, Variant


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
