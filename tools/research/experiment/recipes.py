"""Recipes: TOML files that set an experiment's settings (``--recipe NAME|FILE``).

A recipe's values become the defaults of the command line's flags, so a flag given beside
``--recipe`` overrides its value, and both go through one checker (cli.check_flags). Fields
(all optional, RECIPE_FIELDS): ``flow_through`` (list of segments), ``detour_probability``,
``config`` (a TOML relative to the recipe file, for every model or a table naming both
encoders), ``checkpoint``, ``average_last``, ``seeds``, ``epochs`` and ``train_minutes`` (a
number for every model or a table naming both encoders; epochs 0 = the preset's, minutes 0 =
no limit)."""

from __future__ import annotations

import tomllib
from pathlib import Path

from tools.research.experiment import ExperimentError
from tools.research.experiment.studies import ENCODERS

RECIPES_DIR = Path(__file__).resolve().parents[1] / "recipes"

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
PER_ENCODER = ("epochs", "train_minutes", "config")  # one value, or a table of both encoders
INTEGER_FIELDS = ("average_last", "seeds", "epochs")
TEXT_FIELDS = ("flow_through", "config", "checkpoint")


class RecipeError(ExperimentError):
    """A recipe file that cannot be used; the message names the file and the field."""


def recipe_names() -> list[str]:
    return sorted(p.stem for p in RECIPES_DIR.glob("*.toml"))


def recipe_path(spec: str) -> Path:
    """The file of ``--recipe SPEC``: a path to a TOML file, or the name of one in
    RECIPES_DIR."""
    path = Path(spec)
    if path.is_file():
        return path
    named = RECIPES_DIR / f"{spec}.toml"
    if named.is_file():
        return named
    raise RecipeError(
        f"--recipe {spec}: no such file, and no recipe of that name in {RECIPES_DIR} "
        f"(recipes: {' '.join(recipe_names()) or 'none'})"
    )


def _check_type(path: Path, key: str, value, values: list) -> None:
    for v in values:
        if key in TEXT_FIELDS:
            if not isinstance(v, str):
                expected = "TOML file names" if key == "config" else "text"
                raise RecipeError(f"{path}: {key} = {value!r}: expected {expected}")
            continue
        # A quoted number would pass a flag's parser; in TOML it is a typing slip, and so is
        # true for 1.
        if isinstance(v, str):
            raise RecipeError(f"{path}: {key} = {value!r}: expected numbers, not strings")
        whole = isinstance(v, int) and not isinstance(v, bool)
        if key in INTEGER_FIELDS and not whole:
            raise RecipeError(f"{path}: {key} = {value!r}: expected whole numbers")
        if not whole and not isinstance(v, float):
            raise RecipeError(f"{path}: {key} = {value!r}: expected numbers")


def load_recipe(path: Path) -> dict[str, tuple]:
    """A recipe as ``{destination: (value as written, the flag's value)}`` (``epochs`` as a
    list of one or two numbers, ``config`` as two paths, ...): each value's type is checked
    here, its range by the command line's checker (cli.parse)."""
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise RecipeError(f"{path}: not valid TOML ({exc})") from None
    except OSError as exc:
        raise RecipeError(f"{path}: {exc}") from None
    found: dict = {}
    for key, value in data.items():
        if key not in RECIPE_FIELDS:
            raise RecipeError(
                f"{path}: unknown field {key!r}; a recipe sets {', '.join(RECIPE_FIELDS)}"
            )
        if key in PER_ENCODER and isinstance(value, dict):
            if set(value) != set(ENCODERS):  # both named: a default left implicit misleads
                raise RecipeError(
                    f"{path}: {key} = {value!r}: expected "
                    f"{'a file name' if key == 'config' else 'a number'} or a table with "
                    f"the keys {' and '.join(ENCODERS)}"
                )
            values = [value[e] for e in ENCODERS]
        elif key in PER_ENCODER:
            values = [value] if key == "epochs" else [value, value]
        elif key in ("seeds", "flow_through"):
            if not isinstance(value, list):
                raise RecipeError(f"{path}: {key} = {value!r}: expected a list")
            values = value
        else:
            values = [value]
        _check_type(path, key, value, values)
        if key == "config":
            values = [path.parent / v for v in values]
        as_flag = values if key in (*PER_ENCODER, "seeds", "flow_through") else values[0]
        found[key] = (value, as_flag)
    return found
