"""A chunked checkpoint with another run-time setting: the same weights, normalisation and
data, the temporal-ensembling coefficient ``[model] ensemble_decay`` changed (m < 0 weighs
the newest chunk most; learning.chunked.ensembling_weights). The variant names the file it
came from and its SHA-256, so a table of variants traces back to the trained weights.

    python tools/research/policy_variant.py --policy run/best.pt --ensemble-decay -0.5 \\
        --out runs/variants/best-m-0.5.pt
"""

from __future__ import annotations

import argparse
import hashlib
import sys
from pathlib import Path

from learning.checkpoint import CheckpointError, load_checkpoint, save_checkpoint_state
from learning.config import ConfigError
from learning.families import config_from_dict


def ensemble_decay_variant(policy: Path, decay: float, out: Path) -> dict:
    """Write ``out``: ``policy`` with ``ensemble_decay = decay``; the variant's contents.
    :class:`CheckpointError` for a checkpoint of another family, an existing ``out`` or a
    decay the configuration refuses."""
    if out.exists():
        raise CheckpointError(f"{out}: exists; a variant never overwrites a file")
    state = load_checkpoint(policy)
    if state.get("family") != "chunked":
        raise CheckpointError(
            f"{policy}: family {state.get('family')!r}; ensemble_decay is a setting of the "
            "chunked family"
        )
    config = {**state["config"], "model": {**state["config"]["model"], "ensemble_decay": decay}}
    try:
        config_from_dict(config).validate()
    except ConfigError as exc:
        raise CheckpointError(f"--ensemble-decay: {exc}") from None
    digest = hashlib.sha256(policy.read_bytes()).hexdigest()
    variant = {**state, "config": config, "variant_of": {"path": str(policy), "sha256": digest}}
    out.parent.mkdir(parents=True, exist_ok=True)
    save_checkpoint_state(out, variant)
    return variant


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--policy", type=Path, required=True, help="a chunked checkpoint (.pt)")
    parser.add_argument(
        "--ensemble-decay",
        type=float,
        required=True,
        help="temporal-ensembling coefficient m (ACT's 0.01; m < 0 weighs the newest chunk most)",
    )
    parser.add_argument("--out", type=Path, required=True, help="the variant (.pt); must not exist")
    args = parser.parse_args(argv)
    try:
        ensemble_decay_variant(args.policy, args.ensemble_decay, args.out)
    except CheckpointError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
