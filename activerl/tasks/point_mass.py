"""The PointMaze point mass, stepped on MuJoCo directly.

The model is Gymnasium-Robotics' PointMaze MuJoCo model for a maze layout (built by
`PointMazeEnv(maze_map=..., continuing_task=True)`, scale 1, ball radius 0.1, timestep 0.01).
One step is what `PointEnv.step` does: clip the action to [-1, 1], clip the velocity to +-5,
set the control, one `mj_step` (a test checks the two agree exactly). Calling MuJoCo
directly is ~2x faster than going through the wrapper, which matters for 4M-step datasets.

A simulator state is `[qpos (x, y), qvel (vx, vy)]` float64; for this model it is also the
observation.
"""

from __future__ import annotations

import contextlib
import io
import warnings

import mujoco
import numpy as np

from activerl.tasks.maze_layouts import MazeLayout

BALL_RADIUS = 0.1  # particle_geom size in Gymnasium-Robotics' point maze XML
VELOCITY_LIMIT = 5.0  # PointEnv._clip_velocity
SIM_DIM = 4  # qpos (2) + qvel (2)
# MuJoCo lets the ball sink into a wall while in contact (soft contacts; at speed 5 the ball moves
# 0.05 a step): generated data reach 0.039 deep. Such states must stay valid for reset_to.
WALL_PENETRATION_TOLERANCE = 0.06


def build_point_maze_model(layout: MazeLayout) -> mujoco.MjModel:
    """Gymnasium-Robotics' PointMaze MuJoCo model for `layout` (walls as unit boxes)."""
    # gymnasium-robotics prints an unrelated Adroit notice to stderr on import; keep it quiet.
    with warnings.catch_warnings(), contextlib.redirect_stderr(io.StringIO()):
        warnings.simplefilter("ignore")
        from gymnasium_robotics.envs.maze.point_maze import PointMazeEnv

    env = PointMazeEnv(maze_map=layout.maze_map(), continuing_task=True)
    model = env.point_env.model
    if (model.nq, model.nv, model.nu) != (2, 2, 2):
        raise RuntimeError(f"unexpected PointMaze model: nq={model.nq} nv={model.nv} nu={model.nu}")
    return model


def wall_distance(layout: MazeLayout, xy: np.ndarray) -> np.ndarray:
    """Euclidean distance from each point to the nearest wall cell (0 inside a wall or outside).

    xy: [..., 2] PointMaze coordinates. The map is surrounded by walls, so every free point
    has a finite distance.
    """
    p = np.asarray(xy, dtype=np.float64)
    flat = p.reshape(-1, 2)
    walls = np.argwhere(layout.walls)  # [W, 2] (row, col)
    centres = layout.cell_to_xy(walls)  # [W, 2]
    # Distance from a point to an axis-aligned unit box centred at c.
    d = np.abs(flat[:, None, :] - centres[None, :, :]) - 0.5  # [P, W, 2]
    outside = np.linalg.norm(np.maximum(d, 0.0), axis=-1)  # [P, W]
    dist = outside.min(axis=1)
    nrows, ncols = layout.shape
    off_map = (np.abs(flat[:, 0]) > ncols / 2) | (np.abs(flat[:, 1]) > nrows / 2)
    dist[off_map] = 0.0
    return dist.reshape(p.shape[:-1])


def ball_in_wall(layout: MazeLayout, xy: np.ndarray, tolerance: float = WALL_PENETRATION_TOLERANCE):
    """True where a ball of radius 0.1 at xy overlaps a wall by more than `tolerance`."""
    return wall_distance(layout, xy) < BALL_RADIUS - tolerance


class PointMassSim:
    """One MuJoCo model + data; `step` and `set_state` are all the physics activerl needs."""

    def __init__(self, layout: MazeLayout, model: mujoco.MjModel | None = None):
        self.layout = layout
        self.model = build_point_maze_model(layout) if model is None else model
        self.data = mujoco.MjData(self.model)
        self.dt = float(self.model.opt.timestep)

    def set_state(self, sim_state: np.ndarray) -> None:
        """Exactly this state, with MuJoCo's other per-step memory (warm start, time) cleared,
        so the next step does not depend on what the simulator did before."""
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:] = sim_state[:2]
        self.data.qvel[:] = sim_state[2:4]
        mujoco.mj_forward(self.model, self.data)

    def state(self) -> np.ndarray:
        return np.concatenate([self.data.qpos, self.data.qvel])

    def step(self, action) -> None:
        """PointEnv.step: clip action, clip velocity, one mj_step."""
        d = self.data
        np.clip(d.qvel, -VELOCITY_LIMIT, VELOCITY_LIMIT, out=d.qvel)
        d.ctrl[0] = min(max(float(action[0]), -1.0), 1.0)
        d.ctrl[1] = min(max(float(action[1]), -1.0), 1.0)
        mujoco.mj_step(self.model, d)
