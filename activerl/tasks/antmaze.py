"""AntMaze tasks: D4RL's six antmaze datasets, generated locally (`antmaze_generator`), and the
paper's 30%-subsampled variants.

Names (D4RL's): `antmaze-umaze`, `antmaze-umaze-diverse`, `antmaze-{medium,large}-{play,diverse}`,
and each with `-30` (a seeded 30% of its episodes, whole: the paper's tasks). The MDP is
`AntMazeEnv(maze)`: D4RL's evaluation start and goal, reward 1 and terminal within 0.5 of the goal,
horizon 700 (umaze) or 1000. rho-hat (`candidate_pool`) is the full dataset's states (the paper:
"candidate start states drawn from the full dataset").

Datasets (Minari, under `activerl.datasets.cache.minari_root()`):
`activerl/antmaze-<maze>[-<variant>]-v0`, 1M transitions (D4RL's size) with seed 0, `-n<N>-s<S>`
for another size or seed; the `-30` one is derived with `subsample_episodes(full, 0.3, seed=S)`.
The walking ant that drives the data is the shipped `ant-walker` policy; its weights' SHA-256 is
in the dataset's metadata, so data from a retrained walker is never mixed up with the old.
`activerl data make antmaze-medium-play --workers 2` generates in 2 processes and resumes a
stopped generation from its shards (`shard_dir`).

Normalised score: D4RL's for antmaze, 100 x the success rate (returns are 0 or 1: the episode ends
at the first reward).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from activerl.datasets import minari_io
from activerl.datasets.transitions import Transitions
from activerl.tasks.antmaze_env import MAZE_SCALING, NQ, OBS_DIM, SIM_DIM, AntMazeEnv, antmaze
from activerl.tasks.antmaze_generator import DATA_HORIZON, check_variant, generate_antmaze, generator_version
from activerl.tasks.base import MazeView, ReferenceReturns, Task, seeded
from activerl.tasks.dataset_store import (
    ShardGeneratedData,
    check_row_layout,
    checked_num_samples,
    dataset_ids,
    load_or_subsample,
    write_generated,
)

DATASET_SIZE = 1_000_000  # D4RL's antmaze datasets
SUBSAMPLE_FRACTION = 0.3  # the paper keeps 30% of the trajectories
WALKER = "ant-walker"
# (maze, data variant) of D4RL's six datasets, by task name
DATASETS = {
    "antmaze-umaze": ("umaze", "umaze"),
    "antmaze-umaze-diverse": ("umaze", "diverse"),
    "antmaze-medium-play": ("medium", "play"),
    "antmaze-medium-diverse": ("medium", "diverse"),
    "antmaze-large-play": ("large", "play"),
    "antmaze-large-diverse": ("large", "diverse"),
}


class AntMazeTask(ShardGeneratedData, Task):
    family = "antmaze"
    obs_dim = OBS_DIM
    act_dim = 8
    sim_dim = SIM_DIM
    parallel_generation = True
    # a run's summary keeps each trajectory's start as the torso's (x, y): the report draws no more,
    # and the whole 29 values of an active run's ~1,300 starts alone would be 150 KB
    start_features = 2

    def __init__(self, dataset: str, subsample: bool = False, num_samples: int | None = None, seed: int = 0,
                 data_root: str | Path | None = None):
        if dataset not in DATASETS:
            raise ValueError(f"unknown antmaze dataset {dataset!r}; known: {', '.join(DATASETS)}")
        self.maze, self.variant = DATASETS[dataset]
        check_variant(self.maze, self.variant)
        self.dataset = dataset
        self.subsample = bool(subsample)
        self.name = dataset + ("-30" if subsample else "")
        self.horizon = antmaze(self.maze).horizon
        self.num_samples = checked_num_samples(num_samples, DATASET_SIZE)
        self.seed = int(seed)
        # the Minari ids of the full data and of the data this task starts from (the same if not subsampled)
        self.full_dataset_id, self.dataset_id = dataset_ids(
            dataset, self.num_samples, DATASET_SIZE, self.seed, "30" if self.subsample else None)
        self._data_root = None if data_root is None else Path(data_root)
        self._offline: Transitions | None = None

    # --- environment ---
    def make_env(self, seed: int | None = None) -> AntMazeEnv:
        return seeded(AntMazeEnv(self.maze), seed)

    # --- datasets ---
    @property
    def shard_dir(self) -> Path:
        """Where a generation keeps its finished shards until the dataset is stored."""
        return self.data_root / ".work" / f"{self.dataset}-shards-{self.seed}-{self.num_samples}"

    def _generator_metadata(self) -> dict:
        from activerl.tasks.behavior_policy import read_shipped_info

        return {"generator": "activerl.tasks.antmaze_generator.generate_antmaze",
                "generator_version": generator_version(self.maze, self.variant),
                "maze": self.maze, "variant": self.variant,
                "horizon": DATA_HORIZON, "num_samples": self.num_samples, "seed": self.seed,
                "behavior_policy": WALKER,
                "behavior_policy_sha256": read_shipped_info(WALKER)["weights_sha256"]}

    def _run_generator(self, progress, workers: int) -> tuple[Transitions, dict]:
        return generate_antmaze(self.maze, self.variant, self.num_samples, self.seed, progress=progress,
                                workers=workers, work_dir=self.shard_dir)

    def _write(self, t: Transitions, dataset_id: str, metadata: dict) -> None:
        write_generated(
            t, dataset_id, self.data_root, self.make_env(), NQ, metadata,
            f"activerl {self.name}: D4RL-style antmaze-{self.maze} {self.variant} data, the walking ant "
            f"driven by breadth-first waypoints ({len(t)} transitions; rewards and terminals relabelled "
            f"to the evaluation goal)",
            self.reference_returns, self._summary, self.shard_dir, mid_episode_terminals=True)

    def _checked(self, t: Transitions, dataset_id: str) -> Transitions:
        """`t` if its rows have AntMaze's layout, else a ValueError naming the dataset."""
        return check_row_layout(t, dataset_id, self.data_root, self.name, OBS_DIM, SIM_DIM,
                                f"antmaze-{self.maze}", "[x, y, qpos[2:15], qvel]", "[qpos, qvel]")

    def offline_dataset(self, progress: bool = True) -> Transitions:
        if not self.subsample:
            return self.full_dataset(progress)
        if self._offline is None:
            t = load_or_subsample(
                self.dataset_id, self.data_root, self._generator_metadata(), self.name, self.full_dataset_id,
                lambda: self.full_dataset(progress), SUBSAMPLE_FRACTION, self.seed, self._write)
            self._offline = self._checked(t, self.dataset_id)
        return self._offline

    def positions(self, observations: np.ndarray) -> np.ndarray:
        """The torso's (x, y) in D4RL's frame."""
        return np.asarray(observations)[..., :2]

    def maze_view(self) -> MazeView:
        """The maze2d layout (a cell 1 x 1) the antmaze scales by 4, positions mapped into it."""
        maze = antmaze(self.maze)

        def to_layout(xy: np.ndarray) -> np.ndarray:
            return maze.to_gymnasium_robotics(xy) / MAZE_SCALING

        return MazeView(maze.layout, None, to_layout(maze.goal_xy), to_layout)

    # --- scores ---
    @property
    def reference_returns(self) -> ReferenceReturns:
        return ReferenceReturns(random=0.0, expert=1.0, source="D4RL antmaze: 100 x the success rate")

    @property
    def d4rl_reference_returns(self) -> ReferenceReturns:
        return self.reference_returns

    def describe(self) -> str:
        data = "30% of the episodes" if self.subsample else "full dataset"
        cached = "cached" if minari_io.dataset_exists(self.dataset_id, self.data_root) else "not generated"
        return (f"{self.name}: antmaze-{self.maze} ({self.variant} data), horizon {self.horizon}, "
                f"{self.num_samples:,} generated transitions (seed {self.seed}), {data}; "
                f"{self.dataset_id} {cached}")
