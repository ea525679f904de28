"""What the command lines share for a task other than pick-and-place: its grid points from its
own grid flag, its own options, and a clear refusal (exit code 2) of another task's."""

from __future__ import annotations

import argparse

from bilateral.tasks import Task, TaskError, get_task, task_names

#: The grid flags of the command lines and their argparse destinations.
GRID_FLAGS = {"--positions": "positions", "--heights": "heights", "--points": "points"}


def add_points_argument(parser: argparse.ArgumentParser) -> None:
    """``--points``: the grid of a task whose grid flag it is (docs/tasks.md)."""
    parser.add_argument(
        "--points",
        type=float,
        nargs="+",
        help="the grid points of a task whose grid flag is --points (a task of your own, "
        "docs/tasks.md), in its unit",
    )


def _flag(dest: str) -> str:
    return "--" + dest.replace("_", "-")


def task_points_and_options(
    parser: argparse.ArgumentParser,
    args: argparse.Namespace,
    task: Task,
    which: str,
    refused: tuple[tuple[str, bool], ...] = (),
) -> tuple[tuple[float, ...], dict]:
    """``task``'s grid points (its grid flag's values, else its default ``which`` grid:
    ``"collect"`` or ``"eval"``) and the options it takes that were given, as keywords for its
    function. Exits 2 through ``parser`` on another task's grid flag or option, on a flag of
    ``refused`` that is on, on a point off the grid or on a bad option."""

    def options_of(t: Task) -> tuple[str, ...]:
        return t.collect_options if which == "collect" else t.eval_options

    own = set(options_of(task))
    others = {o for name in task_names() for o in options_of(get_task(name))} - own
    given = [flag for flag, dest in GRID_FLAGS.items()
             if flag != task.grid_flag and getattr(args, dest, None) is not None]  # fmt: skip
    given += [flag for flag, on in refused if on]
    given += [_flag(d) for d in sorted(others)
              if hasattr(args, d) and getattr(args, d) != parser.get_default(d)]  # fmt: skip
    if given:
        parser.error(
            f"{', '.join(given)}: not for --task {task.name} (its grid is {task.grid_flag})"
        )
    values = getattr(args, GRID_FLAGS.get(task.grid_flag, ""), None)
    default = task.collect_grid if which == "collect" else task.eval_grid
    points = default if values is None else tuple(values)
    try:
        for point in points:
            task.check_point(point)
    except TaskError as exc:
        parser.error(f"{task.grid_flag}: {exc}")
    if task.check_options is not None:
        task.check_options(parser, args)
    options = {d: getattr(args, d) for d in options_of(task)
               if getattr(args, d, None) != parser.get_default(d)}  # fmt: skip
    return points, options
