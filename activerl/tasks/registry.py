"""The named tasks: `get_task("maze2d-large-hard")`.

Names: `maze2d-{umaze,medium,large}` (full data) and `maze2d-{umaze,medium,large}-{easy,medium,hard}`
(pruned). The paper's three are maze2d-medium-easy, maze2d-large-easy and maze2d-large-hard.
"""

from __future__ import annotations

from collections.abc import Callable

from activerl.tasks.base import Task
from activerl.tasks.maze2d import Maze2dTask
from activerl.tasks.maze_layouts import LAYOUTS, PRUNE_REGIONS

# name -> factory(num_samples, seed) building the task
_TASKS: dict[str, Callable[[int | None, int], Task]] = {}


def register(name: str, factory: Callable[[int | None, int], Task]) -> None:
    if name in _TASKS:
        raise ValueError(f"task {name!r} is already registered")
    _TASKS[name] = factory


def task_names() -> list[str]:
    return list(_TASKS)


def get_task(name: str, num_samples: int | None = None, seed: int = 0) -> Task:
    """The task `name`; `num_samples` / `seed` choose the size and seed of its generated full
    dataset (default: D4RL's size, seed 0), part of the dataset's cache key."""
    if name not in _TASKS:
        raise ValueError(f"unknown task {name!r}; known: {', '.join(task_names())}")
    return _TASKS[name](num_samples, seed)


def _maze_factory(maze: str, region: str | None):
    return lambda num_samples, seed: Maze2dTask(maze, region, num_samples=num_samples, seed=seed)


for _maze in LAYOUTS:
    register(f"maze2d-{_maze}", _maze_factory(_maze, None))
    for _region in PRUNE_REGIONS[_maze]:
        register(f"maze2d-{_maze}-{_region}", _maze_factory(_maze, _region))


def _locomotion_factory(env: str, level: str, subsample: bool):
    from activerl.tasks.locomotion import LocomotionTask

    return lambda num_samples, seed: LocomotionTask(env, level, subsample, num_samples=num_samples, seed=seed)


for _env in ("halfcheetah", "hopper", "walker2d"):
    for _level in ("random", "medium"):
        register(f"{_env}-{_level}", _locomotion_factory(_env, _level, False))
        register(f"{_env}-{_level}-30", _locomotion_factory(_env, _level, True))
