"""The walking ant as AntMaze's low-level controller: walk from where the ant is towards a waypoint.

The policy (`activerl behavior train ant-walker`, shipped as `ant-walker`) was trained on
`ant_walker_env`'s observation, the 27-D body state and a unit direction. An AntMaze observation
is its simulator state [x, y, qpos[2:15], qvel[:14]], so the controller's input is that body
state and the unit vector from the torso's (x, y) to the waypoint (D4RL's generator gave its
policy the same vector at length 10; ours trained on unit vectors, as OGBench's).
"""

from __future__ import annotations

import numpy as np

from activerl.tasks import ant_walker_env
from activerl.tasks.antmaze_env import NU, OBS_DIM
from activerl.tasks.behavior_policy import BehaviorPolicy, load_shipped

SHIPPED_NAME = "ant-walker"


class AntWaypointController:
    """`act(observations, waypoints)`: actions that walk each ant towards its waypoint."""

    def __init__(self, policy: BehaviorPolicy):
        if (policy.spec.obs_dim, policy.spec.act_dim) != (ant_walker_env.OBS_DIM, NU):
            raise ValueError(f"behaviour policy for {policy.env!r} maps {policy.spec.obs_dim} -> "
                             f"{policy.spec.act_dim}; the walking ant maps {ant_walker_env.OBS_DIM} -> {NU}")
        self.policy = policy

    @staticmethod
    def shipped() -> AntWaypointController:
        return AntWaypointController(load_shipped(SHIPPED_NAME))

    @staticmethod
    def policy_input(observations: np.ndarray, waypoints: np.ndarray) -> np.ndarray:
        """[B, 29] walker observations from AntMaze observations [B, 29] and waypoints [B, 2] or
        [2] (D4RL (x, y)); a waypoint exactly at the torso has no direction: ValueError."""
        obs = np.asarray(observations, dtype=np.float64)
        if obs.ndim != 2 or obs.shape[1] != OBS_DIM:
            raise ValueError(f"Expect AntMaze observations of shape [B, {OBS_DIM}], actually: {obs.shape}")
        offset = np.broadcast_to(np.asarray(waypoints, dtype=np.float64), (len(obs), 2)) - obs[:, :2]
        dist = np.linalg.norm(offset, axis=1)
        bad = np.flatnonzero(~(dist > 0.0))  # zero or NaN
        if len(bad):
            i = int(bad[0])
            raise ValueError(f"ant controller: row {i}'s waypoint {offset[i] + obs[i, :2]} is at its torso "
                             f"(x, y) = {obs[i, :2]} or not finite: no direction to walk in")
        return ant_walker_env.observation(obs, offset / dist[:, None])

    def act(self, observations: np.ndarray, waypoints: np.ndarray,
            rng: np.random.Generator | None = None) -> np.ndarray:
        """Actions [B, 8] in [-1, 1]: the policy's tanh(mean), or a policy sample if `rng` is given
        (any action noise, as D4RL's N(0, 0.2^2), is the data generator's to add)."""
        return self.policy.act(self.policy_input(observations, waypoints), rng)
