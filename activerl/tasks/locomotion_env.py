"""Gymnasium's MuJoCo v5 locomotion envs (HalfCheetah, Hopper, Walker2d) as `ResettableEnv`s.

The MDP is Gymnasium v5's, with its default arguments: observation = concat(qpos[1:], qvel)
(Hopper and Walker2d clip the observed velocities to +-10), its reward, `terminated` when
Hopper / Walker2d become unhealthy (never for HalfCheetah), and `truncated` after `horizon`
steps (1000, Gymnasium's and D4RL's time limit). `reset` is v5's noisy reset around the
initial pose. The simulator state is concat(qpos, qvel), float64, root x included.

Note: observations are returned as float32 (the datasets' dtype), where Gymnasium returns
float64; the float64 simulator state is what `sim_state` / `reset_to` carry.
Note: the wrapped env is built from its class, not `gym.make`: the time limit is counted here,
and the passive checker and order-enforcing wrappers would only add per-step overhead.
"""

from __future__ import annotations

import dataclasses
import importlib

import gymnasium as gym
import numpy as np

from activerl.tasks.base import ResettableEnv


@dataclasses.dataclass(frozen=True)
class LocomotionSpec:
    name: str  # activerl name, e.g. "hopper"
    gym_id: str  # Gymnasium id, e.g. "Hopper-v5"
    entry_point: str  # module:Class of Gymnasium's env
    obs_dim: int
    act_dim: int
    nq: int  # qpos length; the sim state is [qpos (nq), qvel (nv)]
    nv: int
    # observed velocities are clipped to +-this (None: not clipped)
    velocity_clip: float | None


ENVS = {
    "halfcheetah": LocomotionSpec("halfcheetah", "HalfCheetah-v5",
                                  "gymnasium.envs.mujoco.half_cheetah_v5:HalfCheetahEnv", 17, 6, 9, 9, None),
    "hopper": LocomotionSpec("hopper", "Hopper-v5", "gymnasium.envs.mujoco.hopper_v5:HopperEnv",
                             11, 3, 6, 6, 10.0),
    "walker2d": LocomotionSpec("walker2d", "Walker2d-v5", "gymnasium.envs.mujoco.walker2d_v5:Walker2dEnv",
                               17, 6, 9, 9, 10.0),
}
HORIZON = 1000  # Gymnasium's max_episode_steps for these envs, and D4RL's


def locomotion_spec(name: str) -> LocomotionSpec:
    if name not in ENVS:
        raise ValueError(f"unknown locomotion env {name!r}; known: {', '.join(ENVS)}")
    return ENVS[name]


def _load(entry_point: str):
    module, cls = entry_point.split(":")
    return getattr(importlib.import_module(module), cls)


class LocomotionEnv(ResettableEnv):
    """One of `ENVS` with its time limit counted here, resettable to any simulator state.

    minari_dataset_id: the Minari id of the task data that goes with this env, kept as
    `self.minari_dataset_id` (set by `gym.make("activerl/<task>-v0")`; no effect on the MDP).
    """

    metadata = {"render_modes": []}

    def __init__(self, env: str = "hopper", horizon: int = HORIZON, minari_dataset_id: str | None = None):
        self.spec_ = locomotion_spec(env)
        self.horizon = int(horizon)
        if self.horizon <= 0:
            raise ValueError(f"Expect `horizon` to be positive, actually: {horizon}")
        self.minari_dataset_id = minari_dataset_id
        self.inner = _load(self.spec_.entry_point)()
        self.model, self.data = self.inner.model, self.inner.data
        if (self.model.nq, self.model.nv) != (self.spec_.nq, self.spec_.nv):
            raise RuntimeError(f"{self.spec_.gym_id}: model has nq={self.model.nq}, nv={self.model.nv}; "
                               f"activerl expects {self.spec_.nq}, {self.spec_.nv}")
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(self.spec_.obs_dim,),
                                                dtype=np.float32)
        self.action_space = self.inner.action_space
        self.sim_dim = self.spec_.nq + self.spec_.nv
        self._t = 0

    @property
    def name(self) -> str:
        return self.spec_.name

    def _obs(self) -> np.ndarray:
        return self.inner._get_obs().astype(np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if options and "sim_state" in options:
            return self.reset_to(options["sim_state"])
        obs, info = self.inner.reset(seed=seed)
        self._t = 0
        return obs.astype(np.float32), info

    def check_sim_state(self, sim_state) -> np.ndarray:
        s = np.asarray(sim_state, dtype=np.float64)
        if s.shape != (self.sim_dim,):
            raise ValueError(f"{self.spec_.gym_id}: `sim_state` must have shape ({self.sim_dim},) = "
                             f"[qpos ({self.spec_.nq}), qvel ({self.spec_.nv})], got shape {s.shape}")
        if not np.all(np.isfinite(s)):
            raise ValueError(f"{self.spec_.gym_id}: `sim_state` must be finite, got {s.tolist()}")
        return s

    def reset_to(self, sim_state) -> tuple[np.ndarray, dict]:
        s = self.check_sim_state(sim_state)
        self.inner.set_state(s[: self.spec_.nq], s[self.spec_.nq:])
        self._t = 0
        return self._obs(), {}

    def sim_state(self) -> np.ndarray:
        return np.concatenate([self.data.qpos, self.data.qvel]).astype(np.float64)

    def state_from_observation(self, observation, x: float = 0.0) -> np.ndarray:
        """The simulator state whose observation is `observation`, with root x = `x`.

        Exact where the observation holds the whole state: the dynamics and the reward do not
        depend on x. Hopper and Walker2d clip observed velocities to +-10, so an observation
        with a velocity at the clip bound does not determine the state: ValueError.
        (A float32 observation gives a float32-rounded state, not a dataset's float64 one.)
        """
        o = np.asarray(observation, dtype=np.float64)
        if o.shape != (self.spec_.obs_dim,):
            raise ValueError(f"{self.spec_.gym_id}: `observation` must have shape ({self.spec_.obs_dim},), "
                             f"got shape {o.shape}")
        if not np.all(np.isfinite(o)):
            raise ValueError(f"{self.spec_.gym_id}: `observation` must be finite, got {o.tolist()}")
        qvel = o[self.spec_.nq - 1:]
        clip = self.spec_.velocity_clip
        if clip is not None and np.any(np.abs(qvel) >= clip):
            bad = int(np.flatnonzero(np.abs(qvel) >= clip)[0])
            raise ValueError(f"{self.spec_.gym_id}: observed velocity qvel[{bad}] = {qvel[bad]} is at the "
                             f"clip bound +-{clip}, so the observation does not determine the state; "
                             f"reset from the stored simulator state instead")
        return np.concatenate([[float(x)], o[: self.spec_.nq - 1], qvel])

    def step(self, action):
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (self.spec_.act_dim,):
            raise ValueError(f"{self.spec_.gym_id}: action must have shape ({self.spec_.act_dim},), "
                             f"got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{self.spec_.gym_id}: action {a.tolist()} at step {self._t} is not finite")
        obs, reward, terminated, _, info = self.inner.step(a)
        self._t += 1
        return obs.astype(np.float32), float(reward), bool(terminated), self._t >= self.horizon, info

    def env_spec(self) -> gym.envs.registration.EnvSpec:
        """How Minari (and `gym.make`) rebuilds this env."""
        return gym.envs.registration.EnvSpec(
            id=f"activerl/{self.spec_.gym_id}", entry_point="activerl.tasks.locomotion_env:LocomotionEnv",
            kwargs={"env": self.spec_.name, "horizon": self.horizon})

    def close(self):
        self.inner.close()
