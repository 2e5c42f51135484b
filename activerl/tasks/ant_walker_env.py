"""The walking ant's training env: AntMaze's ant on an open floor, rewarded for walking along a
commanded direction (OGBench's directional locomotion task, on D4RL's 10 Hz, torque-30 ant).

The MDP:
- observation float32 29-D = [qpos[2:15], qvel[:14], direction (2)]: the 27-D body state (torso
  z, torso quaternion, 8 joint angles, then every velocity; no torso x, y) and the commanded
  direction as a unit 2-vector in the world's (x, y). `observation` builds it from any simulator
  state, so an AntMaze observation (which is its simulator state) maps onto it too.
- action in [-1, 1]^8, as `antmaze_env`: a torque of 30x the action, 10 Hz (dt 0.1 s).
- reward: the torso's (x, y) displacement over the step along the direction, over dt: its speed
  along the command in m/s. Nothing else (no healthy, control or contact terms).
- direction: uniform on the circle, drawn at reset and again after every `resample_every` (100)
  steps, from the env's seeded generator; the step that ends a block is scored on the old one,
  and its observation carries the new one.
- terminated when unhealthy after the step: flipped (`antmaze_env.flipped`), torso z outside
  [0.2, 1.0] (D4RL's ant and Gymnasium Ant's `healthy_z_range`), or a non-finite state.
- truncated at `horizon` (1000) steps.
- reset: standing at the origin, qpos0 with D4RL's noise (qpos + U(-0.1, 0.1), qvel +
  N(0, 0.1^2)), as AntMaze's evaluation reset.

Note: OGBench's reward is the displacement itself (`Δxy·z`); ours divides it by dt = 0.1, so it
is 10x theirs, on the scale of Gymnasium Ant's forward reward (a velocity), for which the SAC
defaults were tuned.
Note: the model is `antmaze_env.build_ant_maze_model(None)`: the same ant, solver and contact
settings as the maze, without walls (MuJoCo's floor plane has no edge).
"""

from __future__ import annotations

import gymnasium as gym
import mujoco
import numpy as np

from activerl.tasks.antmaze_env import (
    FRAME_SKIP,
    NQ,
    NU,
    NV,
    RESET_QPOS_NOISE,
    RESET_QVEL_NOISE,
    SIM_DIM,
    TIMESTEP,
    build_ant_maze_model,
    flipped,
    step_ant,
)
from activerl.tasks.base import ResettableEnv

DT = TIMESTEP * FRAME_SKIP  # 0.1 s per step
BODY_DIM = NQ - 2 + NV  # 27: the simulator state without the torso's x, y
OBS_DIM = BODY_DIM + 2  # [body state, direction]
HEALTHY_Z = (0.2, 1.0)  # D4RL ant.py and Gymnasium Ant's healthy_z_range, both ends included
RESAMPLE_EVERY = 100  # OGBench's resample_interval
HORIZON = 1000


def observation(sim_state: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """[..., 29] float32 = [qpos[2:15], qvel[:14], direction] from simulator states [..., 29]
    ([qpos, qvel], as AntMaze's observations are) and unit directions [..., 2]."""
    s = np.asarray(sim_state)
    z = np.broadcast_to(np.asarray(direction, np.float32), s.shape[:-1] + (2,))
    return np.concatenate([s[..., 2:].astype(np.float32), z], axis=-1)


def healthy(sim_state: np.ndarray) -> bool:
    """Finite, not flipped, torso z within HEALTHY_Z."""
    s = np.asarray(sim_state)
    return bool(np.all(np.isfinite(s)) and HEALTHY_Z[0] <= s[2] <= HEALTHY_Z[1] and not flipped(s[:NQ]))


class AntWalkerEnv(ResettableEnv):
    """The direction-following task on the open floor (see the module docstring).

    resample_every: steps between direction draws (OGBench's 100).
    """

    metadata = {"render_modes": []}

    def __init__(self, horizon: int = HORIZON, resample_every: int = RESAMPLE_EVERY):
        self.horizon, self.resample_every = int(horizon), int(resample_every)
        for name in ("horizon", "resample_every"):
            if getattr(self, name) <= 0:
                raise ValueError(f"Expect `{name}` to be positive, actually: {getattr(self, name)}")
        self.model = build_ant_maze_model(None)
        self.data = mujoco.MjData(self.model)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(OBS_DIM,), dtype=np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(NU,), dtype=np.float32)
        self.sim_dim = SIM_DIM
        self.direction = np.array([1.0, 0.0])
        self._t = 0

    @property
    def name(self) -> str:
        return "ant-walker"

    def _draw_direction(self) -> np.ndarray:
        angle = self.np_random.uniform(0.0, 2.0 * np.pi)
        return np.array([np.cos(angle), np.sin(angle)])

    def _obs(self) -> np.ndarray:
        return observation(self.sim_state(), self.direction)

    def _info(self) -> dict:
        return {"xy": self.data.qpos[:2].copy(), "direction": self.direction.copy(),
                "flipped": bool(flipped(self.data.qpos)), "healthy": healthy(self.sim_state())}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if options and "sim_state" in options:
            return self.reset_to(options["sim_state"], options.get("direction"))
        qpos = self.model.qpos0 + self.np_random.uniform(-RESET_QPOS_NOISE, RESET_QPOS_NOISE, size=NQ)
        qvel = RESET_QVEL_NOISE * self.np_random.standard_normal(NV)
        return self.reset_to(np.concatenate([qpos, qvel]))

    def reset_to(self, sim_state, direction=None) -> tuple[np.ndarray, dict]:
        """This simulator state [qpos, qvel] with `direction` (a nonzero 2-vector, made unit) or,
        if None, a fresh draw; the step count and the resampling clock restart."""
        s = np.asarray(sim_state, dtype=np.float64)
        if s.shape != (SIM_DIM,) or not np.all(np.isfinite(s)):
            raise ValueError(f"ant-walker: `sim_state` must be {SIM_DIM} finite numbers [qpos ({NQ}), "
                             f"qvel ({NV})], got shape {s.shape}: {s.tolist()}")
        if direction is None:
            self.direction = self._draw_direction()
        else:
            d = np.asarray(direction, dtype=np.float64)
            norm = float(np.hypot(*d)) if d.shape == (2,) else 0.0
            if not np.isfinite(norm) or norm == 0.0:
                raise ValueError(f"ant-walker: `direction` must be a finite nonzero 2-vector, "
                                 f"got {d.tolist()}")
            self.direction = d / norm
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:], self.data.qvel[:] = s[:NQ], s[NQ:]
        mujoco.mj_forward(self.model, self.data)
        self._t = 0
        return self._obs(), self._info()

    def sim_state(self) -> np.ndarray:
        return np.concatenate([self.data.qpos, self.data.qvel])

    def step(self, action):
        xy = self.data.qpos[:2].copy()
        step_ant(self.model, self.data, action, "ant-walker", self._t)
        self._t += 1
        reward = float((self.data.qpos[:2] - xy) @ self.direction / DT)
        info = self._info()  # the direction this step was scored on
        if self._t % self.resample_every == 0:
            self.direction = self._draw_direction()
        return self._obs(), reward, not info["healthy"], self._t >= self.horizon, info
