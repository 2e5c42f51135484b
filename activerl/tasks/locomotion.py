"""Locomotion tasks: D4RL's halfcheetah / hopper / walker2d random and medium datasets, generated
locally on Gymnasium's MuJoCo v5 envs, and the paper's 30%-subsampled variants.

Names: `<env>-<level>` (the full generated dataset) and `<env>-<level>-30` (a seeded 30% of its
episodes, whole: the paper's tasks), env in halfcheetah, hopper, walker2d, level in random,
medium. For every one, rho-hat (`candidate_pool`) is the full dataset of the same env and level,
and `offline_dataset` is the data the agent starts from (the subsampled one for `-30`).

Datasets (Minari, under `activerl.datasets.cache.minari_root()`), after the maze tasks' layout:
- `activerl/<env>-<level>-v0`: 1M transitions (D4RL's size) with seed 0;
  `activerl/<env>-<level>-n<N>-s<S>-v0` for another size N or seed S.
- `activerl/<env>-<level>-30[-n<N>-s<S>]-v0`: the subsample, derived from the full one with
  `subsample_episodes(full, 0.3, seed=S)`.
random: uniform random actions. medium: the shipped SAC behaviour policy
`activerl/tasks/behavior_policies/<env>-medium.json` with sampled actions (the stochastic
SAC policy, as it acts online); its weights' SHA-256 is part of the dataset's metadata, so a
retrained policy is never mixed up with data from the old one.

Normalised scores use D4RL's reference returns (d4rl/infos.py) for these envs. They were measured
on D4RL's v2 envs under mujoco-py, not re-measured on Gymnasium v5: the two MDPs share the
models, rewards and termination rules, so the numbers are comparable but not identical.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from activerl.datasets import minari_io
from activerl.datasets.transitions import Transitions
from activerl.tasks.base import ReferenceReturns, Task, seeded
from activerl.tasks.dataset_store import checked_num_samples, dataset_ids, load_or_generate, load_or_subsample
from activerl.tasks.locomotion_env import ENVS, HORIZON, LocomotionEnv, locomotion_spec
from activerl.tasks.locomotion_generator import GENERATOR_VERSION, generate_locomotion

LEVELS = ("random", "medium")
DATASET_SIZE = 1_000_000  # D4RL's random and medium datasets
SUBSAMPLE_FRACTION = 0.3  # the paper keeps 30% of the trajectories
D4RL_REFERENCE_RETURNS = {  # d4rl/infos.py, <env>-*-v2 (random, expert)
    "halfcheetah": (-280.178953, 12135.0),
    "hopper": (-20.272305, 3234.3),
    "walker2d": (1.629008, 4592.3),
}
N_ENVS = 16  # envs stepped in lockstep by the generator (part of the data's meaning)


class LocomotionTask(Task):
    family = "locomotion"
    horizon = HORIZON

    def __init__(self, env: str, level: str, subsample: bool = False, num_samples: int | None = None,
                 seed: int = 0, data_root: str | Path | None = None):
        self.env_spec = locomotion_spec(env)
        if level not in LEVELS:
            raise ValueError(f"unknown locomotion level {level!r}; known: {', '.join(LEVELS)}")
        self.env, self.level, self.subsample = env, level, bool(subsample)
        self.name = f"{env}-{level}" + ("-30" if subsample else "")
        self.obs_dim, self.act_dim = self.env_spec.obs_dim, self.env_spec.act_dim
        self.sim_dim = self.env_spec.nq + self.env_spec.nv
        self.num_samples = checked_num_samples(num_samples, DATASET_SIZE)
        self.seed = int(seed)
        # the Minari ids of the full data and of the data this task starts from (the same if not subsampled)
        self.full_dataset_id, self.dataset_id = dataset_ids(
            f"{env}-{level}", self.num_samples, DATASET_SIZE, self.seed, "30" if self.subsample else None)
        self._data_root = None if data_root is None else Path(data_root)
        self._full: Transitions | None = None
        self._offline: Transitions | None = None

    # --- environment ---
    def make_env(self, seed: int | None = None) -> LocomotionEnv:
        return seeded(LocomotionEnv(self.env, self.horizon), seed)

    # --- datasets ---
    def _behavior_policy(self):
        from activerl.tasks.behavior_policy import load_shipped

        return load_shipped(f"{self.env}-medium")

    def _generator_metadata(self) -> dict:
        # "generator" names the generator as stored datasets record it (checked on load), from
        # when it lived in activerl.datasets: a new name would reject every dataset already made.
        meta = {"generator": "activerl.datasets.locomotion_generator.generate_locomotion",
                "generator_version": GENERATOR_VERSION, "env": self.env, "gym_id": self.env_spec.gym_id,
                "level": self.level, "horizon": self.horizon, "num_samples": self.num_samples,
                "seed": self.seed, "n_envs": N_ENVS}
        if self.level == "medium":
            policy = self._behavior_policy()
            meta["behavior_policy"] = f"{self.env}-medium"
            meta["behavior_policy_sha256"] = policy.info["weights_sha256"]
        return meta

    def _write(self, t: Transitions, dataset_id: str, metadata: dict) -> None:
        env = LocomotionEnv(self.env, self.horizon)
        ref = self.reference_returns
        what = "uniform random actions" if self.level == "random" else "the shipped SAC medium policy"
        minari_io.write_minari(
            t, dataset_id, self.data_root, observation_space=env.observation_space,
            action_space=env.action_space, nq=self.env_spec.nq, env_spec=env.env_spec(), metadata=metadata,
            description=f"activerl {self.name}: D4RL-style {self.level} data ({what}) on "
                        f"{self.env_spec.gym_id} ({len(t)} transitions)",
            ref_min_score=ref.random, ref_max_score=ref.expert, overwrite=True)
        env.close()

    def _generate(self, progress: bool) -> Transitions:
        from activerl.progress import progress_for

        policy = None
        if self.level == "medium":
            behavior = self._behavior_policy()
            policy = behavior.act  # act(obs, rng): a policy sample per env
        with progress_for(self.name, progress) as p:
            return generate_locomotion(self.env, policy, self.num_samples, self.seed, n_envs=N_ENVS,
                                       horizon=self.horizon, label=self.level, progress=p)

    def full_dataset(self, progress: bool = True) -> Transitions:
        """The full generated dataset (generated and written on first use)."""
        if self._full is None:
            self._full = load_or_generate(self.full_dataset_id, self.data_root, self._generator_metadata(),
                                          self.name, lambda: self._generate(progress), self._write)
        return self._full

    def offline_dataset(self, progress: bool = True) -> Transitions:
        if not self.subsample:
            return self.full_dataset(progress)
        if self._offline is None:
            self._offline = load_or_subsample(
                self.dataset_id, self.data_root, self._generator_metadata(), self.name, self.full_dataset_id,
                lambda: self.full_dataset(progress), SUBSAMPLE_FRACTION, self.seed, self._write)
        return self._offline

    # --- scores ---
    @property
    def reference_returns(self) -> ReferenceReturns:
        """D4RL's published returns (no measurement of our own: see the module docstring)."""
        return self.d4rl_reference_returns

    @property
    def d4rl_reference_returns(self) -> ReferenceReturns:
        random, expert = D4RL_REFERENCE_RETURNS[self.env]
        return ReferenceReturns(random=random, expert=expert,
                                source=f"d4rl/infos.py ({self.env}-*-v2 on mujoco-py), applied unchanged to "
                                       f"Gymnasium {self.env_spec.gym_id}")

    def describe(self) -> str:
        data = "30% of the episodes" if self.subsample else "full dataset"
        cached = "cached" if minari_io.dataset_exists(self.dataset_id, self.data_root) else "not generated"
        return (f"{self.name}: locomotion {self.env_spec.gym_id} {self.level}, horizon {self.horizon}, "
                f"{self.num_samples:,} generated transitions (seed {self.seed}), {data}; "
                f"{self.dataset_id} {cached}")


def episode_returns(t: Transitions) -> np.ndarray:
    """Undiscounted return of each episode of `t` (by `episode_ids`), in order."""
    ids = t.episode_ids
    starts = np.flatnonzero(np.concatenate([[True], ids[1:] != ids[:-1]]))
    return np.add.reduceat(t.rewards.astype(np.float64), starts)


ENV_NAMES = tuple(ENVS)
