"""What a task is: an environment that can be reset to any state, its offline data, its
candidate initial states (rho-hat), its horizon and its reference returns.

Implementations live in one module per family (`maze2d.py`, later `locomotion.py`, ...)
and register themselves in `activerl.tasks.registry`.
"""

from __future__ import annotations

import abc
import dataclasses
from collections.abc import Callable
from pathlib import Path

import gymnasium as gym
import numpy as np

from activerl.datasets.cache import minari_root
from activerl.datasets.transitions import Transitions
from activerl.tasks.maze_layouts import MazeLayout, PruneRegion


class ResettableEnv(gym.Env):
    """A Gymnasium env whose simulator can be put in an arbitrary state.

    `reset_to(sim_state)` sets the exact simulator state (qpos then qvel), restarts the
    episode's step count and time limit, and returns `(observation, info)` like `reset`.
    A state of the wrong shape, non-finite, or inside a wall raises `ValueError`.
    """

    @abc.abstractmethod
    def reset_to(self, sim_state: np.ndarray) -> tuple[np.ndarray, dict]: ...

    @abc.abstractmethod
    def sim_state(self) -> np.ndarray:
        """The current simulator state (qpos then qvel), as `reset_to` accepts it."""


def seeded(env: gym.Env, seed: int | None) -> gym.Env:
    """`env` as `Task.make_env(seed)` returns it: reset with `seed` and its action space seeded
    (so sampled random actions repeat), or untouched when `seed` is None."""
    if seed is not None:
        env.reset(seed=seed)
        env.action_space.seed(seed)
    return env


@dataclasses.dataclass(frozen=True)
class ReferenceReturns:
    random: float
    expert: float
    source: str  # where the numbers come from (a benchmark command, or D4RL's infos.py)

    def normalize(self, returns) -> np.ndarray:
        r = np.asarray(returns, dtype=np.float64)
        return 100.0 * (r - self.random) / (self.expert - self.random)


@dataclasses.dataclass(frozen=True)
class MazeView:
    """A task drawn on a maze2d layout (the maze figures): the layout, the pruned region, the goal,
    and the map from the task's `positions` into the layout's frame (PointMaze (X, Y), a cell 1)."""

    layout: MazeLayout
    region: PruneRegion | None
    goal_xy: np.ndarray  # in the layout's frame
    to_layout: Callable[[np.ndarray], np.ndarray] | None = None  # None: positions are in it already

    def layout_xy(self, xy) -> np.ndarray:
        xy = np.asarray(xy, dtype=np.float64)
        return xy if self.to_layout is None else self.to_layout(xy)


class Task(abc.ABC):
    name: str
    family: str  # "maze2d", "locomotion", ...: selects exploration defaults
    horizon: int  # episode length of the original MDP
    obs_dim: int
    act_dim: int
    sim_dim: int  # length of a simulator state vector
    # The leading observation columns a run's summary keeps exactly at each trajectory's start
    # (tasks with `positions`); None: the whole observation.
    start_features: int | None = None
    # `full_dataset(workers=n)` generates in n processes (`activerl data make --workers`)
    parallel_generation: bool = False
    # Numeric `info` entries of an episode's last step that each evaluation averages over its
    # episodes into `eval_<name>` (Go1: the share that fell, the distance walked)
    episode_fields: tuple[str, ...] = ()

    @abc.abstractmethod
    def make_env(self, seed: int | None = None) -> ResettableEnv:
        """The original MDP: `reset` draws from rho; `reset_to` starts anywhere."""

    def make_collection_env(self, seed: int | None = None) -> ResettableEnv:
        """Where the agent collects its new data: the evaluation MDP (`make_env`) unless the task
        evaluates elsewhere than it lets the agent explore (go1-hard, explored on go1-medium)."""
        return self.make_env(seed)

    @abc.abstractmethod
    def offline_dataset(self) -> Transitions:
        """The data the agent starts with (pruned / subsampled), generated if missing."""

    # where the task's datasets are stored (None: `activerl.datasets.cache.minari_root()`)
    _data_root: Path | None = None

    @property
    def data_root(self) -> Path:
        return minari_root() if self._data_root is None else self._data_root

    def full_dataset(self) -> Transitions:
        """The task's whole generated dataset (the offline data before pruning or subsampling)."""
        raise NotImplementedError(f"task {self.name!r} has no full dataset")

    def candidate_pool(self) -> Transitions:
        """rho-hat's support: the valid initial states (by default the full, unpruned
        dataset's states). Only candidates are drawn from it; the agent never trains on it."""
        return self.full_dataset()

    def candidate_states(self, rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Draw n candidates from rho-hat: (sim_states [n, sim_dim], observations [n, obs])."""
        pool = self.candidate_pool()
        idx = rng.integers(0, len(pool), size=n)
        return pool.sim_states[idx], pool.observations[idx]

    def small_candidate_pool(self) -> Transitions | None:
        """rho-hat where it is a small fixed pool of starts (the roundabout's 64), which a run's
        compact summary scores whole after every epoch; None where rho-hat is a dataset's states."""
        return None

    def positions(self, observations: np.ndarray) -> np.ndarray | None:
        """The planar (x, y) positions of observations [N, obs_dim] -> [N, 2], for the figures of
        where collected data went; None for a task without them (or whose positions are in its
        simulator states: `trajectory_positions`). A run's summary keeps each trajectory's start
        (`start_record`) exactly, leading with its position."""
        return None

    def trajectory_positions(self, t: Transitions) -> np.ndarray | None:
        """(x, y) [N, 2] of every row of `t` for the figures; by default `positions` of its
        observations (a task whose observation holds no position reads its simulator states)."""
        return self.positions(t.observations)

    def start_record(self, t: Transitions, rows: np.ndarray) -> np.ndarray:
        """What a run's summary keeps exactly of each trajectory's first row (`rows`: their
        indices), leading with the row's (x, y) of `trajectory_positions`: by default the
        observation's first `start_features` columns (all where None)."""
        return t.observations[rows, :self.start_features]

    def maze_view(self) -> MazeView | None:
        """How the maze figures draw this task; None for a task that is no maze."""
        return None

    def at_rest(self, sim_states: np.ndarray, observations: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The same candidates with every velocity set to zero (AgentConfig.start_at_rest), for a
        task whose state says where the velocities are; others cannot."""
        raise NotImplementedError(f"task {self.name!r} cannot start its candidates at rest")

    @property
    @abc.abstractmethod
    def reference_returns(self) -> ReferenceReturns:
        """Our own measured random / expert returns on this environment."""

    def reference_returns_or_none(self) -> ReferenceReturns | None:
        """The references, or None while they are not measured yet (a task's description says so)."""
        try:
            return self.reference_returns
        except (FileNotFoundError, KeyError):
            return None

    @property
    def d4rl_reference_returns(self) -> ReferenceReturns | None:
        """D4RL's published ones (only to set numbers beside published tables)."""
        return None

    def normalized_score(self, returns, reference: str = "ours") -> np.ndarray:
        if reference == "ours":
            return self.reference_returns.normalize(returns)
        if reference == "d4rl":
            ref = self.d4rl_reference_returns
            if ref is None:
                raise ValueError(f"task {self.name!r} has no D4RL reference returns")
            return ref.normalize(returns)
        raise ValueError(f"unknown reference {reference!r}; known: ours, d4rl")

    def describe(self) -> str:
        """One line for `activerl data list`."""
        return f"{self.name}: {self.family}, horizon {self.horizon}"
