"""The studies: the models each trains, as TOML data in ``tools/research/studies/NAME.toml``.

A study is a list of ``[[variant]]`` tables: ``name`` (runs are ``NAME-s<seed>``), ``encoder``,
``each`` (each-layer input), ``label``, and optionally ``mask`` (where the image enters, by a
name of MASKS), ``group`` (the budget unit) and ``[variant.train]`` / ``[variant.model]`` fields
set on top of the preset."""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path

from learning.evaluate import PAPER_TABLE1 as PAPER_TABLE  # noqa: F401  (the report's)
from learning.evaluate import PAPER_TABLE1_POSITIONS as PAPER_POSITIONS  # noqa: F401
from tools.research.experiment import ExperimentError

STUDIES_DIR = Path(__file__).resolve().parents[1] / "studies"
ENCODERS = ("mlp", "spatial-softmax")
ENCODER_LABEL = {"mlp": "CNN + MLP", "spatial-softmax": "CNN + spatial softmax"}
#: Evaluated checkpoints are copied (weights only) to OUT/models/ when each is at most this.
MAX_COMMITTED_MB = 5.0

#: Image-input masks by name: one flag per LSTM layer, then the output layer's.
MASKS = {
    "output": lambda n: [False] * n + [True],
    "first-output": lambda n: [True] + [False] * (n - 1) + [True],
    "first-half": lambda n: [k < n // 2 for k in range(n)] + [False],
    "second-half": lambda n: [k >= n // 2 for k in range(n)] + [False],
}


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


_FIELDS = {"name", "encoder", "each", "label", "mask", "group", "train", "model"}


def _frozen(value):
    return tuple(_frozen(v) for v in value) if isinstance(value, list) else value


def load_study(path: Path) -> tuple[Variant, ...]:
    """The variants of a study file; a bad one is an ExperimentError naming file and field."""
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ExperimentError(f"{path}: {exc}") from None
    variants = []
    for k, table in enumerate(data.get("variant", [])):
        where = f"{path}: variant {k + 1}"
        unknown = set(table) - _FIELDS
        if unknown:
            raise ExperimentError(f"{where}: unknown fields {sorted(unknown)}")
        for key in ("name", "encoder", "each"):
            if key not in table:
                raise ExperimentError(f"{where}: missing {key!r}")
        if table["encoder"] not in ENCODERS:
            raise ExperimentError(f"{where}: encoder {table['encoder']!r}: expected {ENCODERS}")
        if not isinstance(table["each"], bool):
            raise ExperimentError(f"{where}: each = {table['each']!r}: expected true or false")
        if table.get("mask", "") not in ("", *MASKS):
            raise ExperimentError(f"{where}: mask {table['mask']!r}: expected one of {list(MASKS)}")
        variants.append(
            Variant(
                name=table["name"],
                encoder=table["encoder"],
                each=table["each"],
                label=table.get("label", ""),
                mask=table.get("mask", ""),
                group=table.get("group", "table1"),
                train=tuple((f, _frozen(v)) for f, v in table.get("train", {}).items()),
                model=tuple((f, _frozen(v)) for f, v in table.get("model", {}).items()),
            )
        )
    names = [v.name for v in variants]
    if not variants or len(set(names)) != len(names):
        raise ExperimentError(f"{path}: expected [[variant]] tables with distinct names")
    return tuple(variants)


#: Every study of STUDIES_DIR by its file's stem (``table1``, ``open-questions``).
STUDIES = {p.stem: load_study(p) for p in sorted(STUDIES_DIR.glob("*.toml"))}
TABLE1 = STUDIES["table1"]
OPEN_QUESTIONS = STUDIES["open-questions"]
