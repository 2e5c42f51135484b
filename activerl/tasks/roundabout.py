"""The roundabout task: the paper's CARLA roundabout on highway-env (`activerl.tasks.roundabout_env`).

The MDP: `RoundaboutDrivingEnv(traffic=True, start_noise=True)`: the ego enters from the south
(its start drawn as the data's, `START_NOISE`), IDM traffic, exits east +1, north 0, west +5,
horizon 125 policy steps (25 s at 5 Hz). `reset_to` restores a whole scene, the ego and every car
(`activerl.tasks.roundabout_state`).

Data (Minari, under `activerl.datasets.cache.minari_root()`): `activerl/roundabout-v0`, 500,000
transitions of the route expert alternating the north and east exits, seed 0
(`activerl.tasks.roundabout_generator`); `activerl/roundabout-n<N>-s<S>-v0` for another size or
seed. It never takes the west exit. `activerl data make roundabout --workers 2` generates it in 2
processes; a generation that is stopped resumes from the shards it finished (`shard_dir`), and
the arrays are the same either way.

rho-hat (`candidate_pool`): the paper's 8 points equidistant on the ring (`ring_waypoint(k)`, outer
lane), the ego there at the expert's cruising speed facing along the ring, the other cars spawned
as at a reset (those within `START_CLEARANCE` of the ego removed); `CANDIDATE_DRAWS` seeded traffic
draws per point, each a one-step episode (a zero action) from that start.

Normalised score: 100 (R - R_random) / (R_expert - R_random), with R_random a uniform random policy
and R_expert the route expert to the west exit, both from the evaluation starts (the env's reset),
measured by `benchmarks/reference_returns.py` into `reference_returns.json`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from activerl.datasets import minari_io
from activerl.datasets.transitions import Transitions
from activerl.tasks.base import ReferenceReturns, Task, seeded
from activerl.tasks.dataset_store import ShardGeneratedData, checked_num_samples, dataset_ids, write_generated
from activerl.tasks.roundabout_env import (
    EGO_FEATURES,
    EXITS,
    OBS_DIM,
    RING_POINTS,
    RoundaboutDrivingEnv,
    ring_waypoint,
)
from activerl.tasks.roundabout_expert import CRUISE_SPEED
from activerl.tasks.roundabout_generator import DATA_EXITS, GENERATOR_VERSION, generate_roundabout
from activerl.tasks.roundabout_state import HEADER_DIM, STATE_DIM
from activerl.tasks.scores import REFERENCE_RETURNS_FILE, reference_file

DATASET_SIZE = 500_000  # the paper's CARLA data
CANDIDATE_DRAWS = 8  # traffic draws per ring point in rho-hat
ENV_KWARGS = {"traffic": True, "start_noise": True}  # the task's MDP (also its Gymnasium spec)


class RoundaboutTask(ShardGeneratedData, Task):
    name = "roundabout"
    family = "roundabout"
    obs_dim = OBS_DIM
    act_dim = 2
    sim_dim = STATE_DIM
    # A run's summary keeps the ego's kinematics at each trajectory's start, not the 5 neighbours:
    # 42 floats a start from rho held 137 of a finetune run's 157 KB (X = 5000, 8 epochs).
    start_features = EGO_FEATURES
    parallel_generation = True

    def __init__(self, num_samples: int | None = None, seed: int = 0, data_root: str | Path | None = None):
        self.num_samples = checked_num_samples(num_samples, DATASET_SIZE)
        self.seed = int(seed)
        # the data's Minari id: the task starts from all of it
        self.full_dataset_id, self.dataset_id = dataset_ids("roundabout", self.num_samples, DATASET_SIZE,
                                                            self.seed)
        self.horizon = self.make_env().horizon
        self._data_root = None if data_root is None else Path(data_root)
        self._pool: Transitions | None = None

    # --- environment ---
    def make_env(self, seed: int | None = None) -> RoundaboutDrivingEnv:
        return seeded(RoundaboutDrivingEnv(**ENV_KWARGS), seed)

    # --- datasets ---
    def _generator_metadata(self) -> dict:
        return {"generator": "activerl.tasks.roundabout_generator.generate_roundabout",
                "generator_version": GENERATOR_VERSION, "exits": list(DATA_EXITS), "env_kwargs": ENV_KWARGS,
                "horizon": self.horizon, "num_samples": self.num_samples, "seed": self.seed,
                "state_dim": STATE_DIM}

    @property
    def shard_dir(self) -> Path:
        """Where a generation keeps its finished shards until the dataset is stored (a stopped one
        resumes from them): beside the dataset store, one directory per seed and size."""
        return self.data_root / ".work" / f"roundabout-shards-{self.seed}-{self.num_samples}"

    def _run_generator(self, progress, workers: int) -> tuple[Transitions, dict]:
        return generate_roundabout(self.num_samples, self.seed, DATA_EXITS, ENV_KWARGS, progress=progress,
                                   workers=workers, work_dir=self.shard_dir)

    def _write(self, t: Transitions, dataset_id: str, metadata: dict) -> None:
        write_generated(
            t, dataset_id, self.data_root, self.make_env(), HEADER_DIM, metadata,
            f"activerl roundabout: the route expert from the south entry to the {' and '.join(DATA_EXITS)} "
            f"exits, alternating, in IDM traffic on highway-env ({len(t)} transitions; infos/qpos + "
            f"infos/qvel = the scene, activerl.tasks.roundabout_state)",
            self.reference_returns_or_none(), self._summary, self.shard_dir)

    def offline_dataset(self, progress: bool = True) -> Transitions:
        return self.full_dataset(progress)

    def candidate_pool(self) -> Transitions:
        """The 8 ring points x `CANDIDATE_DRAWS` traffic draws (module docstring), row i = point
        i // CANDIDATE_DRAWS; seeded by the task's seed, so the same for every run of a task."""
        if self._pool is None:
            self._pool = ring_candidates(self.make_env(), CANDIDATE_DRAWS, self.seed)
        return self._pool

    def small_candidate_pool(self) -> Transitions:
        """rho-hat's 64 rows: small and fixed, so each run's summary keeps their uncertainties."""
        return self.candidate_pool()

    def positions(self, observations: np.ndarray) -> np.ndarray:
        """The ego's absolute (x, y) in highway-env's screen coordinates (y points south)."""
        return np.asarray(observations)[..., :2]

    # --- scores ---
    @property
    def reference_returns(self) -> ReferenceReturns:
        data = reference_file()
        if "roundabout" not in data:
            raise KeyError(f"{REFERENCE_RETURNS_FILE} has no entry for the roundabout; run "
                           f"`python benchmarks/reference_returns.py --families roundabout`")
        entry = data["roundabout"]
        return ReferenceReturns(random=float(entry["random"]["mean"]), expert=float(entry["expert"]["mean"]),
                                source=entry["command"])

    @staticmethod
    def outcomes(returns) -> dict[str, float]:
        """Share of episodes per outcome, read off their returns: an episode earns one exit's reward
        or none, so 1 is the east exit, 5 the west, 0 the north exit, a crash, leaving the road or
        the time limit ("other"; the south exit earns 0 too)."""
        returns = np.asarray(returns, dtype=float)
        if returns.size == 0:
            raise ValueError("Expect at least one episode return, actually: none")
        by_reward = {name: reward for name, (_, reward) in EXITS.items() if reward != 0.0}
        known = {name: float(np.mean(np.isclose(returns, r))) for name, r in by_reward.items()}
        rest = ~np.any([np.isclose(returns, r) for r in by_reward.values()], axis=0)
        if np.any(rest & ~np.isclose(returns, 0.0)):
            bad = returns[rest & ~np.isclose(returns, 0.0)][0]
            raise ValueError(f"roundabout episode return {bad} is no exit's reward "
                             f"({sorted({0.0, *by_reward.values()})})")
        return {**known, "other": float(np.mean(rest))}

    def describe(self) -> str:
        cached = "cached" if minari_io.dataset_exists(self.dataset_id, self.data_root) else "not generated"
        return (f"{self.name}: highway-env roundabout in traffic, horizon {self.horizon}, "
                f"{self.num_samples:,} expert transitions to the {' / '.join(DATA_EXITS)} exits "
                f"(seed {self.seed}), rho-hat the {RING_POINTS} ring points; {self.dataset_id} {cached}")


def ring_candidates(env: RoundaboutDrivingEnv, draws: int, seed: int) -> Transitions:
    """rho-hat's rows: for each ring point k and draw j, the env reset with the ego at point k
    (speed `CRUISE_SPEED`) and traffic seeded by (seed, k, j), then one zero-action step."""
    if draws <= 0:
        raise ValueError(f"Expect `draws` to be positive, actually: {draws}")
    seeds = np.random.SeedSequence(seed).generate_state(RING_POINTS * draws)
    rows = []
    for i in range(RING_POINTS * draws):
        start = dict(ring_waypoint(i // draws), speed=CRUISE_SPEED)
        obs, _ = env.reset(seed=int(seeds[i]), options={"ego_start": start})
        sim = env.sim_state()
        next_obs, reward, terminated, truncated, _ = env.step(np.zeros(2, np.float32))
        rows.append((obs, next_obs, reward, terminated, sim))
    n = len(rows)
    obs, next_obs, rewards, terminals, sims = (np.array(c) for c in zip(*rows, strict=True))
    return Transitions(
        observations=obs.astype(np.float32), actions=np.zeros((n, 2), np.float32),
        rewards=rewards.astype(np.float32), next_observations=next_obs.astype(np.float32),
        terminals=terminals.astype(bool), timeouts=~terminals.astype(bool),
        episode_ids=np.arange(n, dtype=np.int64), sim_states=sims.astype(np.float64),
        source=f"<roundabout rho-hat: {RING_POINTS} ring points x {draws} traffic draws, seed {seed}>")
