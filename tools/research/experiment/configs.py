"""The configuration of each training: the TOML a variant sets over the preset, the
``bilateral-train`` command, and the configuration that command resolves to."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from tools.research.experiment.protocol import Protocol
from tools.research.experiment.studies import Variant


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


def train_command(out: Path, proto: Protocol, variant: Variant, seed: int) -> list:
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
    """The configuration ``bilateral-train`` writes to ``config.json`` for this job: the same
    resolution (learning.families.resolve_config) with the arguments train_command passes."""
    from learning.families import resolve_config

    minutes = (proto.train_minutes or {}).get(variant.encoder)
    config = resolve_config(
        "lstm",
        proto.preset,
        variant.encoder,
        variant.each,
        variant_config(out, proto, variant),
        epochs=proto.epochs_for(variant.encoder),
        seed=seed,
        max_minutes=minutes or None,
    )
    return json.loads(json.dumps(config.to_dict()))


def without_speed_fields(config: dict) -> dict:
    """A configuration without the settings that change only training speed."""
    from learning.config import SPEED_ONLY_TRAIN_FIELDS

    train = {k: v for k, v in config["train"].items() if k not in SPEED_ONLY_TRAIN_FIELDS}
    return {**config, "train": train}
