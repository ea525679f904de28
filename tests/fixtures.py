"""Committed fixtures under tests/data: two trained checkpoints with rollouts they produced,
the configurations of counted recipe runs, and rollout seeds of a committed evaluation. The
suite reads these, never results/, so results/ can be cut or moved without breaking a test."""

import json
from pathlib import Path

DATA = Path(__file__).resolve().parent / "data"

#: Each-layer-free LSTM, CNN + spatial softmax w/o, training seed 1, the Table I data with the
#: flowing operator (made on an AMD EPYC under the pinned releases; results/table1_flow).
LSTM_CHECKPOINT = DATA / "lstm-ss-wo-s1.pt"
LSTM_MADE_ON = "AMD EPYC"
#: Chunked transformer, CNN + MLP w/, `table` preset, training seed 0 (results/chunked).
CHUNKED_CHECKPOINT = DATA / "chunked-mlp-w-s0.pt"


def rollout(policy: str, name: str) -> dict:
    """A committed rollout record (the JSON `bilateral-eval` writes beside each rollout)."""
    return json.loads((DATA / "rollouts" / policy / f"{name}.json").read_text())


def recipe_configs() -> dict[str, dict]:
    """checkpoint path at commit c9256489 -> the full configuration it was trained with."""
    return json.loads((DATA / "recipe_configs.json").read_text())["configs"]


def rollout_seeds() -> list[dict]:
    """(trial, position, seed) of 200 rollouts of results/table1 (evaluation seed 0)."""
    return json.loads((DATA / "rollout_seeds.json").read_text())["rollouts"]
