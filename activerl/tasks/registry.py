"""The named tasks: `get_task("maze2d-large-hard")`, each also a registered Gymnasium env.

Names: `maze2d-{umaze,medium,large}` (full data) and `maze2d-{umaze,medium,large}-{easy,medium,hard}`
(pruned). The paper's three are maze2d-medium-easy, maze2d-large-easy and maze2d-large-hard.
Locomotion: `{halfcheetah,hopper,walker2d}-{random,medium}` and their 30% subsamples `...-30`.
Driving: `roundabout` (highway-env's roundabout as the paper's CARLA one).
AntMaze: `antmaze-umaze`, `antmaze-umaze-diverse`, `antmaze-{medium,large}-{play,diverse}` (D4RL's
six) and their 30% subsamples `...-30`.
Legged robot: `go1-{easy,medium,hard}` (the Unitree Go1 on three terrains), sharing one dataset.

Gymnasium and Minari. Importing `activerl` (or `activerl.tasks`) registers every task's
environment as `activerl/<task>-v0`, and its spec's `kwargs["minari_dataset_id"]` names the
task's dataset (the Minari id its `dataset_id` gives at the default size and seed; the go1 tasks'
is their shared `activerl/go1-flat-v0`):

    import gymnasium as gym, minari
    import activerl  # registers the envs

    env = gym.make("activerl/maze2d-large-hard-v0")
    data = minari.load_dataset(env.spec.kwargs["minari_dataset_id"])  # "activerl/maze2d-large-hard-v0"

Before `minari.load_dataset` finds it, the dataset must be made (`activerl data make
maze2d-large-hard`) and Minari pointed at activerl's store: set `MINARI_DATASETS_PATH` to
`$ACTIVERL_DATA_DIR/minari` (by default `~/.cache/activerl/minari`; see
`activerl.datasets.cache.minari_root`). `gym.make` gives the env `task.make_env()` gives: same
class, arguments, dynamics and rewards; `reset(seed=s)` then equal actions give equal steps. The
env truncates episodes at the task's horizon itself, so the spec has no `max_episode_steps` and
`gym.make` adds no TimeLimit wrapper.

This module imports no family's simulator: each factory imports its task class when called, so
that importing `activerl.tasks` stays light.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import gymnasium as gym

from activerl.tasks.maze_layouts import LAYOUTS, PRUNE_REGIONS

if TYPE_CHECKING:
    from activerl.tasks.base import Task

GYM_NAMESPACE = "activerl"

# name -> factory(num_samples, seed) building the task
_TASKS: dict[str, Callable[[int | None, int], Task]] = {}


def gym_id(name: str) -> str:
    """The Gymnasium id of task `name`'s environment: `activerl/<name>-v0`."""
    return f"{GYM_NAMESPACE}/{name}-v0"


def default_dataset_id(name: str) -> str:
    """The Minari id of task `name`'s dataset at its default size and seed (what its
    `dataset_id` gives; a test holds every family to it): `activerl/<name>-v0`."""
    return f"{GYM_NAMESPACE}/{name}-v0"


def register(name: str, factory: Callable[[int | None, int], Task], entry_point: str,
             env_kwargs: dict, dataset_id: str | None = None) -> None:
    """Add task `name` and register its env with Gymnasium as `gym_id(name)`.

    entry_point / env_kwargs: the env class (`module:Class`) and the arguments that build the env
    `factory(...).make_env()` builds; the spec adds `minari_dataset_id`, which the class accepts:
    `dataset_id`, for tasks that share a dataset, else `default_dataset_id(name)`.
    """
    if name in _TASKS:
        raise ValueError(f"task {name!r} is already registered")
    _TASKS[name] = factory
    gym.register(id=gym_id(name), entry_point=entry_point,
                 kwargs={**env_kwargs, "minari_dataset_id": dataset_id or default_dataset_id(name)})


def task_names() -> list[str]:
    return list(_TASKS)


def get_task(name: str, num_samples: int | None = None, seed: int = 0) -> Task:
    """The task `name`; `num_samples` / `seed` choose the size and seed of its generated full
    dataset (default: D4RL's size, seed 0), part of the dataset's cache key."""
    if name not in _TASKS:
        raise ValueError(f"unknown task {name!r}; known: {', '.join(task_names())}")
    return _TASKS[name](num_samples, seed)


def _maze_factory(maze: str, region: str | None):
    def make(num_samples: int | None, seed: int) -> Task:
        from activerl.tasks.maze2d import Maze2dTask

        return Maze2dTask(maze, region, num_samples=num_samples, seed=seed)

    return make


for _maze in LAYOUTS:
    for _region in (None, *PRUNE_REGIONS[_maze]):
        _name = f"maze2d-{_maze}" + ("" if _region is None else f"-{_region}")
        register(_name, _maze_factory(_maze, _region), "activerl.tasks.maze2d:Maze2dEnv", {"maze": _maze})


def _locomotion_factory(env: str, level: str, subsample: bool):
    def make(num_samples: int | None, seed: int) -> Task:
        from activerl.tasks.locomotion import LocomotionTask

        return LocomotionTask(env, level, subsample, num_samples=num_samples, seed=seed)

    return make


for _env in ("halfcheetah", "hopper", "walker2d"):
    for _level in ("random", "medium"):
        for _subsample in (False, True):
            _name = f"{_env}-{_level}" + ("-30" if _subsample else "")
            register(_name, _locomotion_factory(_env, _level, _subsample),
                     "activerl.tasks.locomotion_env:LocomotionEnv", {"env": _env})


def _roundabout_factory(num_samples: int | None, seed: int) -> Task:
    from activerl.tasks.roundabout import RoundaboutTask

    return RoundaboutTask(num_samples=num_samples, seed=seed)


# The task's MDP; kept in step with activerl.tasks.roundabout.ENV_KWARGS (a test checks).
register("roundabout", _roundabout_factory, "activerl.tasks.roundabout_env:RoundaboutDrivingEnv",
         {"traffic": True, "start_noise": True})

def _antmaze_factory(dataset: str, subsample: bool):
    def make(num_samples: int | None, seed: int) -> Task:
        from activerl.tasks.antmaze import AntMazeTask

        return AntMazeTask(dataset, subsample, num_samples=num_samples, seed=seed)

    return make


# (task name, maze): kept in step with activerl.tasks.antmaze.DATASETS (a test checks)
for _dataset, _maze in (("antmaze-umaze", "umaze"), ("antmaze-umaze-diverse", "umaze"),
                        ("antmaze-medium-play", "medium"), ("antmaze-medium-diverse", "medium"),
                        ("antmaze-large-play", "large"), ("antmaze-large-diverse", "large")):
    for _subsample in (False, True):
        register(_dataset + ("-30" if _subsample else ""), _antmaze_factory(_dataset, _subsample),
                 "activerl.tasks.antmaze_env:AntMazeEnv", {"maze": _maze})


def _go1_factory(terrain: str):
    def make(num_samples: int | None, seed: int) -> Task:
        from activerl.tasks.go1 import Go1Task

        return Go1Task(terrain, num_samples=num_samples, seed=seed)

    return make


# Kept in step with activerl.tasks.go1_terrain.LAYOUTS and go1.DATASET_NAME (a test checks).
for _terrain in ("go1-easy", "go1-medium", "go1-hard"):
    register(_terrain, _go1_factory(_terrain), "activerl.tasks.go1_env:Go1TerrainEnv", {"terrain": _terrain},
             dataset_id=f"{GYM_NAMESPACE}/go1-flat-v0")

# The roundabout's raw environment, with highway-env's fixed south-entry start and every argument
# free (traffic, duration, config, ...).
ROUNDABOUT_ENV_ID = f"{GYM_NAMESPACE}/roundabout-env-v0"
gym.register(id=ROUNDABOUT_ENV_ID, entry_point="activerl.tasks.roundabout_env:RoundaboutDrivingEnv")
