"""Tasks: what a demonstration and an evaluation are about, one place per task.

A :class:`Task` names its grid (pick-and-place: the object's 11 positions; wipe: the pad's 11
heights), the grid's default collection and evaluation points, how an evaluation seeds trial
``t`` at a grid point, and the two functions the command lines call: the collection of
demonstrations (``bilateral-collect --task NAME``) and the policy's evaluation
(``bilateral-eval --task NAME``). Those two are named as ``"module:function"`` and imported
when used, as entry points are: a task's policy rollout lives in ``learning`` (above this
layer), its operator and scene additions here and in ``sim``.

Adding a task: a module (or folder) that builds one :class:`Task` and one
:func:`register_task` call in it, named in :data:`BUILTIN` or, outside this repository, in the
environment variable ``BILATERAL_TASKS`` (docs/tasks.md; docs/examples/reach_task.py is a
worked one).
"""

from __future__ import annotations

import importlib
import os
from collections.abc import Callable
from dataclasses import dataclass


class TaskError(ValueError):
    """An unknown task, a grid point off the task's grid, or a malformed task definition."""


@dataclass(frozen=True)
class Task:
    """One task as the command lines see it."""

    #: The ``--task`` name.
    name: str
    #: One line for ``--help``.
    summary: str
    #: The grid flag of the command lines (``--positions``, ``--heights``) and its unit.
    grid_flag: str
    grid_unit: str
    #: Default grid points of a collection and of an evaluation, in ``grid_unit``.
    collect_grid: tuple[float, ...]
    eval_grid: tuple[float, ...]
    #: Raises TaskError naming the point and the task's range when ``point`` is off its grid.
    check_point: Callable[[float], None]
    #: The seed of trial ``trial`` at grid ``point`` of an evaluation run with ``seed``.
    rollout_seed: Callable[[int, float, int], int]
    #: ``"module:function"``: collect(out, points, per_point, val_per_point, seed, progress,
    #: stop) -> summary dict (points in grid_unit).
    collect: str
    #: ``"module:function"``: evaluate(policy, points, trials, out, workers, seed, progress,
    #: resume, stop, **options) -> report with ``success_rate``; writes out/success.json and
    #: out/success.md (points in grid_unit).
    evaluate: str
    #: The task-specific options of the command lines it takes, as argparse destinations
    #: (the wipe's ``stiffness``, ``rest_s``, ...): passed to ``collect`` / ``evaluate`` as
    #: keywords; another task's option on the command line is refused (exit code 2).
    collect_options: tuple[str, ...] = ()
    eval_options: tuple[str, ...] = ()
    #: check_options(parser, args) validates the task's options (``parser.error`` on bad
    #: ones); None: nothing to check.
    check_options: Callable | None = None
    #: ``"module:function"``: replay_world(episode, path) -> :class:`ReplayWorld`, the task's
    #: simulated world for ``bilateral-replay`` of its episodes; None: not replayable.
    replay: str | None = None

    def resolve(self, which: str) -> Callable:
        """The function ``collect`` or ``evaluate`` names, imported now."""
        reference = getattr(self, which)
        module, _, function = reference.partition(":")
        try:
            return getattr(importlib.import_module(module), function)
        except (ImportError, AttributeError) as exc:
            raise TaskError(f"task {self.name!r}: {which} = {reference!r}: {exc}") from exc


@dataclass
class ReplayWorld:
    """A task's simulated world for a replay (bilateral.replay): the scene set up as the
    episode was recorded, what the recording says came of it and how to tell what came of the
    replay (dicts of the same keys, compared for equality)."""

    scene: object
    #: The recorded outcome, e.g. ``{"lifted": True, "placed": True}``.
    recorded: dict
    #: The replay's outcome, called once after the last tick.
    outcome: Callable[[], dict]
    #: Called after every tick's physics step (the task's own measurements).
    after_write: Callable[[int], None] | None = None


_TASKS: dict[str, Task] = {}
#: The tasks this package defines (imported on first lookup).
BUILTIN = ("bilateral.tasks.pick_place", "bilateral.tasks.wipe")
#: Environment variable naming more task modules, comma-separated (imported on first lookup).
TASKS_ENV = "BILATERAL_TASKS"


def register_task(task: Task) -> Task:
    """Make ``task`` known by its name; a second task of the same name is refused."""
    if not task.name or task.name != task.name.strip().lower():
        raise TaskError(f"task name {task.name!r}: expected a lower-case word")
    known = _TASKS.get(task.name)
    if known is not None and known != task:
        raise TaskError(f"task {task.name!r} is already registered")
    for reference in (task.collect, task.evaluate, task.replay or ":"):
        if ":" not in reference:
            raise TaskError(f"task {task.name!r}: {reference!r}: expected 'module:function'")
    _TASKS[task.name] = task
    return task


def _load_builtin() -> None:
    for module in BUILTIN:
        importlib.import_module(module)
    for module in filter(None, (m.strip() for m in os.environ.get(TASKS_ENV, "").split(","))):
        try:
            importlib.import_module(module)
        except ImportError as exc:
            raise TaskError(f"{TASKS_ENV}: cannot import task module {module!r} ({exc})") from exc


def task_names() -> tuple[str, ...]:
    _load_builtin()
    return tuple(sorted(_TASKS))


def get_task(name: str) -> Task:
    """The task registered as ``name``; TaskError listing the known ones otherwise."""
    _load_builtin()
    try:
        return _TASKS[name]
    except KeyError:
        known = ", ".join(task_names())
        raise TaskError(f"unknown task {name!r}: expected one of {known}") from None
