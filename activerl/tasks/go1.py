"""Go1 tasks: the Unitree Go1 on legged_gym's terrains (`go1_env`, `go1_terrain`), the paper's
legged-robot experiment.

Names: `go1-easy` (49 flat cells), `go1-medium` (5 up-stair pyramids, 5 down-stair pits, 5 cells
of discrete obstacles, 34 flat: where the active phase collects) and `go1-hard` (5 flat, 19 up,
19 down, 6 uneven: where it is evaluated). Each MDP is `Go1TerrainEnv(terrain)`: the 235-D
observation, joint targets through PD control at 50 Hz, legged_gym's reward terms with the fixed
command 0.5 m/s forward, 20 s episodes (horizon 1,000) that end when the trunk touches the ground,
a reset at rest over the centre of a seeded cell.

Data (Minari, under `activerl.datasets.cache.minari_root()`): the three tasks share one dataset,
the scripted trot on flat ground (`go1_generator`): `activerl/go1-flat-v0`, 500,000 transitions
(the paper's 500k) with seed 0, `activerl/go1-flat-n<N>-s<S>-v0` for another size or seed. The
simulator states are stored with it: Minari's infos/qpos holds a state's first 19 values (qpos),
infos/qvel the other 56 (qvel, then the last action, the feet's air times and contacts and MuJoCo's
warm start: `go1_env.STATE_SLICES`). `activerl data make go1-easy --workers 2` generates in 2
processes and resumes a stopped generation from its shards (`shard_dir`).

Collection: `go1-hard`'s agent collects on `go1-medium` (`make_collection_env`, `COLLECTION_TERRAIN`)
and is evaluated on `go1-hard`, as the paper's; `go1-easy` and `go1-medium` collect where they are
evaluated.

rho-hat (`candidate_states`): a dataset row's body state (its pose, joints, velocities and last
action) placed over a cell of the collection terrain drawn uniformly, at an offset uniform over the
cell, keeping its heading and its height above the highest ground under it (`Go1TerrainEnv.place`),
with its observation recomputed there: the 187 heights are those of the terrain it is placed on,
so the uncertainty can prefer the stairs and the obstacles (the data's own heights are all flat).
`candidate_pool` is the dataset whose states are placed.

Positions: the observation holds no world position (body-frame velocities, joints, heights relative
to the base), so `positions` is None and a run's summary reads where a trajectory went off its
simulator states instead (`trajectory_positions`, `start_record`: the base's world (x, y)).

Normalised score: 0 = uniform random actions (the robot falls within ~30 steps: return 0),
100 = the noiseless trot at the command (0.5 m/s) on `go1-easy`, both from the evaluation reset,
the same references for the three tasks; measured by
`python benchmarks/reference_returns.py --families go1` into `reference_returns.json`, which also
records standing still (a zero action) on each terrain.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from activerl.datasets import minari_io
from activerl.datasets.transitions import Transitions
from activerl.tasks.base import ReferenceReturns, Task, seeded
from activerl.tasks.dataset_store import (
    ShardGeneratedData,
    check_row_layout,
    checked_num_samples,
    dataset_ids,
    write_generated,
)
from activerl.tasks.go1_env import (
    HORIZON,
    NQ,
    NU,
    OBS_DIM,
    SIM_DIM,
    STATE_SLICES,
    Go1TerrainEnv,
    task_terrain,
)
from activerl.tasks.go1_generator import (
    DATA_TERRAIN,
    GENERATOR_VERSION,
    NOISE_RANGE,
    SPEED_RANGE,
    generate_go1,
)
from activerl.tasks.go1_terrain import CELL, GRID, LAYOUTS
from activerl.tasks.scores import REFERENCE_RETURNS_FILE, reference_file

DATASET_SIZE = 500_000  # the paper's Go1 data
# The terrain a task's agent collects on, where it is not the task's own: the paper evaluates on
# go1-hard an agent that could explore only go1-medium.
COLLECTION_TERRAIN = {"go1-hard": "go1-medium"}
DATASET_NAME = "go1-flat"  # the shared dataset's id stem (activerl.tasks.registry registers it)
REFERENCE_TERRAIN = DATA_TERRAIN  # the references are measured on flat ground


class Go1Task(ShardGeneratedData, Task):
    family = "go1"
    horizon = HORIZON
    obs_dim = OBS_DIM
    act_dim = NU
    sim_dim = SIM_DIM
    parallel_generation = True
    episode_fields = ("fell", "distance")  # the table's fall rate and metres from the spawn

    def __init__(self, terrain: str, num_samples: int | None = None, seed: int = 0,
                 data_root: str | Path | None = None):
        if terrain not in LAYOUTS:
            raise ValueError(f"unknown Go1 terrain {terrain!r}; known: {', '.join(LAYOUTS)}")
        self.name = self.terrain = terrain
        self.collection_terrain = COLLECTION_TERRAIN.get(terrain, terrain)
        self.num_samples = checked_num_samples(num_samples, DATASET_SIZE)
        self.seed = int(seed)
        # the shared data's Minari id: the task starts from all of it
        self.full_dataset_id, self.dataset_id = dataset_ids(DATASET_NAME, self.num_samples, DATASET_SIZE,
                                                            self.seed)
        self._data_root = None if data_root is None else Path(data_root)
        self._placer: Go1TerrainEnv | None = None

    # --- environment ---
    def make_env(self, seed: int | None = None) -> Go1TerrainEnv:
        return seeded(Go1TerrainEnv(self.terrain), seed)

    def make_collection_env(self, seed: int | None = None) -> Go1TerrainEnv:
        """`go1-hard`'s agent collects on `go1-medium` (the paper); the others on their own terrain."""
        return seeded(Go1TerrainEnv(self.collection_terrain), seed)

    @property
    def placer(self) -> Go1TerrainEnv:
        """An env on the collection terrain, built once: it places and observes candidate states."""
        if self._placer is None:
            self._placer = Go1TerrainEnv(self.collection_terrain)
        return self._placer

    # --- datasets ---
    @property
    def shard_dir(self) -> Path:
        """Where a generation keeps its finished shards until the dataset is stored (the same for
        the three tasks: they share the data)."""
        return self.data_root / ".work" / f"{DATASET_NAME}-shards-{self.seed}-{self.num_samples}"

    def _generator_metadata(self) -> dict:
        return {"generator": "activerl.tasks.go1_generator.generate_go1",
                "generator_version": GENERATOR_VERSION, "terrain": DATA_TERRAIN, "horizon": HORIZON,
                "speed_range": list(SPEED_RANGE), "noise_range": list(NOISE_RANGE),
                "num_samples": self.num_samples, "seed": self.seed, "sim_dim": SIM_DIM}

    def _run_generator(self, progress, workers: int) -> tuple[Transitions, dict]:
        return generate_go1(self.num_samples, self.seed, progress=progress, workers=workers,
                            work_dir=self.shard_dir)

    def _write(self, t: Transitions, dataset_id: str, metadata: dict) -> None:
        # the data's env, whichever task made it
        write_generated(
            t, dataset_id, self.data_root, Go1TerrainEnv(DATA_TERRAIN), NQ, metadata,
            f"activerl go1 tasks: the scripted trot on flat ground ({DATA_TERRAIN}) at {SPEED_RANGE[0]}-"
            f"{SPEED_RANGE[1]} m/s with action noise {NOISE_RANGE[0]}-{NOISE_RANGE[1]} ({len(t)} "
            f"transitions; infos/qpos + infos/qvel = the {SIM_DIM}-value simulator state, "
            f"activerl.tasks.go1_env.STATE_SLICES)",
            self.reference_returns_or_none(), self._summary, self.shard_dir)

    def _checked(self, t: Transitions, dataset_id: str) -> Transitions:
        """`t` if its rows have the Go1 layout with finite simulator states, else a ValueError
        naming the dataset and what is wrong."""
        check_row_layout(t, dataset_id, self.data_root, self.name, OBS_DIM, SIM_DIM, self.name,
                         "48 proprioceptive values + 187 heights")
        bad = np.flatnonzero(~np.isfinite(t.sim_states).all(axis=1))
        if bad.size:
            row = int(bad[0])
            col = int(np.flatnonzero(~np.isfinite(t.sim_states[row]))[0])
            part = next(k for k, v in STATE_SLICES.items() if v.start <= col < v.stop)
            raise ValueError(f"{dataset_id} under {self.data_root}: simulator state of row {row} holds "
                             f"{t.sim_states[row, col]} at index {col} ({part}), {bad.size} rows in all are "
                             f"not finite; regenerate it (`activerl data make {self.name} --force`)")
        return t

    def offline_dataset(self, progress: bool = True) -> Transitions:
        return self.full_dataset(progress)

    # --- rho-hat ---
    def candidate_pool(self) -> Transitions:
        """The body states rho-hat places over the terrain (`candidate_states`): the data's."""
        return self.full_dataset()

    def candidate_states(self, rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
        """n draws of rho-hat (module docstring): each a uniform dataset row's state over a uniform
        cell at a uniform offset in it, (sim_states [n, SIM_DIM], observations [n, OBS_DIM]) there."""
        pool = self.candidate_pool()
        rows = rng.integers(0, len(pool), size=n)
        cells = rng.integers(0, GRID * GRID, size=n)
        offsets = rng.uniform(-CELL / 2, CELL / 2, size=(n, 2))
        sims = self.placer.place(pool.sim_states[rows], cells, offsets, source=task_terrain(DATA_TERRAIN))
        return sims, self.placer.observations(sims)

    def at_rest(self, sim_states: np.ndarray, observations: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The states with their base and joint velocities zeroed, observed again (the velocities
        enter the observation's first six and its joint-speed columns)."""
        sims = np.array(sim_states, dtype=np.float64, copy=True)
        sims[..., STATE_SLICES["qvel"]] = 0.0
        return sims, self.placer.observations(sims)

    def sim_positions(self, sim_states: np.ndarray) -> np.ndarray:
        """The base's world (x, y) of simulator states [..., SIM_DIM] -> [..., 2]."""
        return np.asarray(sim_states)[..., :2]

    def trajectory_positions(self, t: Transitions) -> np.ndarray | None:
        """The base's world (x, y) of each row, read off its simulator state."""
        return None if t.sim_states is None else self.sim_positions(t.sim_states)

    def start_record(self, t: Transitions, rows: np.ndarray) -> np.ndarray:
        """A trajectory's start as the summary keeps it: the base's (x, y) (the observation's
        235 values would cost 940 bytes a start and hold no position)."""
        return self.sim_positions(t.sim_states[rows]).astype(np.float32)

    # --- scores ---
    @property
    def reference_returns(self) -> ReferenceReturns:
        data = reference_file()
        entry = data.get("go1", {}).get("terrains", {}).get(REFERENCE_TERRAIN)
        if entry is None:
            raise KeyError(f"{REFERENCE_RETURNS_FILE} has no go1 entry for {REFERENCE_TERRAIN}; run "
                           f"`python benchmarks/reference_returns.py --families go1`")
        return ReferenceReturns(random=float(entry["random"]["mean"]), expert=float(entry["expert"]["mean"]),
                                source=data["go1"]["command"])

    def describe(self) -> str:
        kinds = ", ".join(f"{n} {k}" for k, n in LAYOUTS[self.terrain].items())
        cached = "cached" if minari_io.dataset_exists(self.dataset_id, self.data_root) else "not generated"
        return (f"{self.name}: Go1 on a 7 x 7 grid ({kinds}), horizon {self.horizon} (20 s), "
                f"{self.num_samples:,} flat-ground trot transitions (seed {self.seed}) shared by the go1 "
                f"tasks, rho-hat their states placed over the cells; {self.dataset_id} {cached}")
