"""The result file of a benchmark (``tools/bench/bench_*.py --json FILE``): checked before the
benchmark runs, so a finished result is never overwritten by accident (``--force`` to
replace it) and a refused run costs no benchmark time; written whole, so a killed write
leaves the old file or the new one, not half of either."""

from __future__ import annotations

import argparse
from pathlib import Path

from bilateral.storage import write_json_atomic


def add_output_flags(parser: argparse.ArgumentParser, required: bool = True) -> None:
    """``--json FILE`` and ``--force``, worded alike in every benchmark."""
    parser.add_argument(
        "--json",
        type=Path,
        required=required,
        help="write the results here (an existing file is kept unless --force)",
    )
    parser.add_argument("--force", action="store_true", help="replace an existing --json file")


def check_output(parser: argparse.ArgumentParser, path: Path | None, force: bool) -> None:
    """Exit 2 with the file named when ``path`` exists and ``force`` is not given, or when it
    names a folder."""
    if path is None:
        return
    if path.is_dir():
        parser.exit(2, f"{parser.prog}: error: --json {path} is a folder; give a file name\n")
    if path.exists() and not force:
        parser.exit(2, f"{parser.prog}: error: --json {path} exists; pass --force to overwrite\n")


def write_result(path: Path, result: dict, indent: int = 2) -> None:
    """``result`` as JSON at ``path`` (its folder made), written whole
    (``bilateral.storage.write_json_atomic``)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    write_json_atomic(path, result, indent)


def print_result(result: dict, width: int, float_format: str = ".2f") -> None:
    """One ``key: value`` line per entry, keys right-aligned to ``width``."""
    for key, value in result.items():
        text = format(value, float_format) if isinstance(value, float) else value
        print(f"{key:>{width}}: {text}")
