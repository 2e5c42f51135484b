"""maze2d tasks: D4RL's maze2d on Gymnasium-Robotics' PointMaze simulator, with their locally
generated datasets and the pruned variants of the paper.

The MDP (D4RL maze2d v1 on the PointMaze model): observation float32 [x, y, vx, vy] in
PointMaze coordinates, action in [-1, 1]^2, reward 1.0 within 0.5 of the goal (the maze's G
cell) after the step, never `terminated`, `truncated` at the horizon (300 / 600 / 800). `reset`
is D4RL's evaluation reset: a uniform free cell (the goal cell included), +-0.1 uniform position
noise and N(0, 0.1) velocity. `reset_to(sim_state)` starts anywhere that is not in a wall.

Datasets (Minari, under `activerl.datasets.cache.minari_root()`):
- `activerl/maze2d-<maze>-v0`: the full generated stream, D4RL's size and seed 0;
  `activerl/maze2d-<maze>-n<N>-s<S>-v0` for another size N or seed S.
- `activerl/maze2d-<maze>-<region>[-n<N>-s<S>]-v0`: the pruned dataset, derived from the full one
  with `prune_region` and written as a dataset of its own.
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np

from activerl.datasets import minari_io
from activerl.datasets.transforms import prune_region
from activerl.datasets.transitions import Transitions
from activerl.tasks.base import MazeView, ReferenceReturns, ResettableEnv, Task, seeded
from activerl.tasks.dataset_store import checked_num_samples, dataset_ids, load_or_generate
from activerl.tasks.maze_generator import GOAL_RADIUS, d4rl_reset_state, generate_maze2d
from activerl.tasks.maze_layouts import LAYOUTS, PRUNE_REGIONS, MazeLayout, PruneRegion
from activerl.tasks.point_mass import SIM_DIM, PointMassSim, ball_in_wall, wall_distance
from activerl.tasks.scores import REFERENCE_RETURNS_FILE
from activerl.tasks.scores import reference_file as _reference_file

HORIZONS = {"umaze": 300, "medium": 600, "large": 800}  # D4RL maze2d v1
DATASET_SIZES = {"umaze": 1_000_000, "medium": 2_000_000, "large": 4_000_000}  # D4RL maze2d v1
D4RL_REFERENCE_RETURNS = {  # d4rl/infos.py, maze2d-*-v1 (random, expert)
    "umaze": (23.85, 161.86),
    "medium": (13.13, 277.39),
    "large": (6.7, 273.99),
}
GENERATOR_VERSION = 1  # bump when the generator's output for a seed changes


class Maze2dEnv(ResettableEnv):
    """A PointMaze maze with D4RL's maze2d protocol. `maze` is "umaze", "medium" or "large".

    minari_dataset_id: the Minari id of the task data that goes with this env, kept as
    `self.minari_dataset_id` (set by `gym.make("activerl/<task>-v0")`; no effect on the MDP).
    """

    metadata = {"render_modes": []}

    def __init__(self, maze: str = "medium", horizon: int | None = None,
                 minari_dataset_id: str | None = None):
        if maze not in LAYOUTS:
            raise ValueError(f"unknown maze {maze!r}; known: {', '.join(LAYOUTS)}")
        self.maze = maze
        self.layout = LAYOUTS[maze]
        self.horizon = HORIZONS[maze] if horizon is None else int(horizon)
        if self.horizon <= 0:
            raise ValueError(f"Expect `horizon` to be positive, actually: {horizon}")
        self.minari_dataset_id = minari_dataset_id
        self.sim = PointMassSim(self.layout)
        self.goal_xy = self.layout.cell_to_xy(self.layout.goal_cell)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(4,), dtype=np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self._t = 0

    def _obs(self) -> np.ndarray:
        d = self.sim.data
        return np.array([d.qpos[0], d.qpos[1], d.qvel[0], d.qvel[1]], np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if options and "sim_state" in options:
            return self.reset_to(options["sim_state"])
        self.sim.set_state(d4rl_reset_state(self.layout, self.np_random))
        self._t = 0
        return self._obs(), {}

    def reset_to(self, sim_state) -> tuple[np.ndarray, dict]:
        s = np.asarray(sim_state, dtype=np.float64)
        if s.shape != (SIM_DIM,):
            raise ValueError(f"maze2d-{self.maze}: `sim_state` must have shape ({SIM_DIM},) "
                             f"= [x, y, vx, vy], got shape {s.shape}")
        if not np.all(np.isfinite(s)):
            raise ValueError(f"maze2d-{self.maze}: `sim_state` must be finite, got {s.tolist()}")
        if ball_in_wall(self.layout, s[:2]):
            raise ValueError(f"maze2d-{self.maze}: `sim_state` {s.tolist()} puts the ball (radius 0.1) "
                             f"inside a wall (distance to the nearest wall "
                             f"{float(wall_distance(self.layout, s[:2])):.3f})")
        self.sim.set_state(s)
        self._t = 0
        return self._obs(), {}

    def sim_state(self) -> np.ndarray:
        return self.sim.state()

    def step(self, action):
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (2,):
            raise ValueError(f"maze2d-{self.maze}: action must have shape (2,), got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"maze2d-{self.maze}: action {a.tolist()} at step {self._t} is not finite")
        self.sim.step(a)
        self._t += 1
        obs = self._obs()
        dist = float(np.hypot(obs[0] - self.goal_xy[0], obs[1] - self.goal_xy[1]))
        reward = 1.0 if dist <= GOAL_RADIUS else 0.0
        return obs, reward, False, self._t >= self.horizon, {"success": dist <= GOAL_RADIUS}

    def env_spec(self) -> gym.envs.registration.EnvSpec:
        """How Minari (and `gym.make`) rebuilds this env."""
        return gym.envs.registration.EnvSpec(
            id=f"activerl/Maze2d-{self.maze}-v0", entry_point="activerl.tasks.maze2d:Maze2dEnv",
            kwargs={"maze": self.maze, "horizon": self.horizon})


class Maze2dTask(Task):
    family = "maze2d"
    obs_dim = 4
    act_dim = 2
    sim_dim = SIM_DIM

    def __init__(self, maze: str, region: str | None = None, num_samples: int | None = None,
                 seed: int = 0, data_root: str | Path | None = None):
        if maze not in LAYOUTS:
            raise ValueError(f"unknown maze {maze!r}; known: {', '.join(LAYOUTS)}")
        if region is not None and region not in PRUNE_REGIONS[maze]:
            raise ValueError(f"unknown region {region!r} for maze {maze}; known: "
                             f"{', '.join(PRUNE_REGIONS[maze])}")
        self.maze = maze
        self.layout: MazeLayout = LAYOUTS[maze]
        self.region: PruneRegion | None = None if region is None else PRUNE_REGIONS[maze][region]
        self.name = f"maze2d-{maze}" + ("" if region is None else f"-{region}")
        self.horizon = HORIZONS[maze]
        self.num_samples = checked_num_samples(num_samples, DATASET_SIZES[maze])
        self.seed = int(seed)
        # the Minari ids of the full stream and of the data this task starts from (the same if unpruned)
        self.full_dataset_id, self.dataset_id = dataset_ids(
            f"maze2d-{maze}", self.num_samples, DATASET_SIZES[maze], self.seed,
            None if self.region is None else self.region.name)
        self.goal_xy = self.layout.cell_to_xy(self.layout.goal_cell)
        self._data_root = None if data_root is None else Path(data_root)
        self._full: Transitions | None = None
        self._offline: Transitions | None = None

    # --- environment ---
    def make_env(self, seed: int | None = None) -> Maze2dEnv:
        return seeded(Maze2dEnv(self.maze, self.horizon), seed)

    def inside_region(self, observations: np.ndarray) -> np.ndarray:
        """True where an observation's (x, y) lies in the pruned region (False if unpruned)."""
        obs = np.asarray(observations)
        if self.region is None:
            return np.zeros(obs.shape[:-1], bool)
        return self.region.contains(self.layout, obs[..., :2])

    # --- datasets ---
    def _generator_metadata(self) -> dict:
        # "generator" names the generator as stored datasets record it (checked on load), from
        # when it lived in activerl.datasets: a new name would reject every dataset already made.
        return {"generator": "activerl.datasets.maze_generator.generate_maze2d",
                "generator_version": GENERATOR_VERSION, "maze": self.maze, "horizon": self.horizon,
                "num_samples": self.num_samples, "seed": self.seed}

    def _write(self, t: Transitions, dataset_id: str, metadata: dict) -> None:
        env = Maze2dEnv(self.maze, self.horizon)
        ref = self.reference_returns_or_none()
        minari_io.write_minari(
            t, dataset_id, self.data_root, observation_space=env.observation_space,
            action_space=env.action_space, nq=2, env_spec=env.env_spec(), metadata=metadata,
            description=f"activerl {self.name}: D4RL-style noisy waypoint-controller data on "
                        f"PointMaze ({len(t)} transitions)",
            ref_min_score=None if ref is None else ref.random,
            ref_max_score=None if ref is None else ref.expert, overwrite=True)

    def full_dataset(self, progress: bool = True) -> Transitions:
        """The full generated stream (generated and written on first use)."""
        if self._full is None:
            self._full = load_or_generate(
                self.full_dataset_id, self.data_root, self._generator_metadata(), self.name,
                lambda: generate_maze2d(self.layout, self.num_samples, self.seed, self.horizon,
                                        progress=progress),
                self._write)
        return self._full

    def offline_dataset(self, progress: bool = True) -> Transitions:
        if self.region is None:
            return self.full_dataset(progress)
        if self._offline is None:
            meta = {**self._generator_metadata(), "region": self.region.name,
                    "region_rule_d4rl": self.region.description, "derived_from": self.full_dataset_id}
            self._offline = load_or_generate(
                self.dataset_id, self.data_root, meta, self.name,
                lambda: prune_region(self.full_dataset(progress), self.inside_region,
                                     region_name=f"{self.name} ({self.region.description})"),
                self._write)
        return self._offline

    def positions(self, observations: np.ndarray) -> np.ndarray:
        """The ball's (x, y): observations are [x, y, vx, vy]."""
        return np.asarray(observations)[..., :2]

    def maze_view(self) -> MazeView:
        return MazeView(self.layout, self.region, self.goal_xy)

    def at_rest(self, sim_states: np.ndarray, observations: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Zero the (vx, vy) of sim states [qpos, qvel] and observations [x, y, vx, vy]."""
        sims, obs = np.array(sim_states, copy=True), np.array(observations, copy=True)
        sims[..., 2:4] = 0.0
        obs[..., 2:4] = 0.0
        return sims, obs

    # --- scores ---
    @property
    def reference_returns(self) -> ReferenceReturns:
        data = _reference_file()
        if self.maze not in data.get("mazes", {}):
            raise KeyError(f"{REFERENCE_RETURNS_FILE} has no entry for maze {self.maze!r}")
        entry = data["mazes"][self.maze]
        return ReferenceReturns(random=float(entry["random"]["mean"]), expert=float(entry["expert"]["mean"]),
                                source=data["command"])

    @property
    def d4rl_reference_returns(self) -> ReferenceReturns:
        random, expert = D4RL_REFERENCE_RETURNS[self.maze]
        return ReferenceReturns(random=random, expert=expert, source="d4rl/infos.py (maze2d v1)")

    def describe(self) -> str:
        pruned = ("full dataset" if self.region is None
                  else f"pruned where {self.region.description} (D4RL x=row, y=col)")
        cached = "cached" if minari_io.dataset_exists(self.dataset_id, self.data_root) else "not generated"
        return (f"{self.name}: maze2d {self.maze}, horizon {self.horizon}, {self.num_samples:,} generated "
                f"transitions (seed {self.seed}), {pruned}; {self.dataset_id} {cached}")
