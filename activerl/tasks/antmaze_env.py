"""D4RL's AntMaze (umaze, medium, large) with the ant of the D4RL datasets, stepped on MuJoCo.

The MDP (D4RL antmaze v2, eval mode): observation float32 29-D = [x, y, qpos[2:15], qvel[:14]],
which is the whole simulator state [qpos (15), qvel (14)]; action in [-1, 1]^8, a torque of 30x
the action on each hip and ankle; 10 Hz control (5 MuJoCo steps of 0.02 s). Reward 1.0 and
`terminated` when the torso's (x, y) is within 0.5 of the evaluation goal after the step, else 0;
`truncated` at the horizon (700 umaze, 1000 medium and large). `reset` is D4RL's evaluation
reset: the ant at the start cell with every qpos + U(-0.1, 0.1) and every qvel + N(0, 0.1^2).
A flipped ant (torso z-axis pointing down) is reported in `info["flipped"]` and does not end the
episode: Gymnasium-Robotics disables the ant's health check and so does D4RL's maze, and data
generation truncates on it itself.

Layouts: the maze2d walls of `maze_layouts.LAYOUTS` (the same maps as D4RL's antmaze
`U_MAZE_TEST`, `BIG_MAZE_TEST`, `HARDEST_MAZE_TEST`), each cell a 4 x 4 block 2 high (D4RL's
maze_size_scaling 4, maze_height 0.5); start cell (1, 1) in all three (D4RL's `r`), goal cell
(3, 1) umaze, (6, 6) medium, (7, 9) large (D4RL's `g`; the maze2d umaze goal is elsewhere).

Frame: D4RL's. The start cell's centre is the origin, x grows with the column and y with the
row (row 0 is the top row of the printed map): cell (i, j) is centred at (4 (j - 1), 4 (i - 1)).
So observations and simulator states read as D4RL's datasets do. Gymnasium-Robotics centres the
maze and flips y: X = x + 4 j0 + 2 - 2 ncols, Y = -y + 2 nrows - 4 i0 - 2 with (i0, j0) the
start cell (`AntMaze.to_gymnasium_robotics` / `from_gymnasium_robotics`).

The ant, built from Gymnasium's `ant.xml` (the same bodies, joints, geoms and masses as D4RL's
`locomotion/assets/ant.xml`) by `build_ant_maze_model`:
- as D4RL: timestep 0.02 with RK4 and frame skip 5; motors of gear 1 and ctrlrange +-30,
  reached as D4RL's NormalizedBoxEnv does, from an action in [-1, 1] (clipped) scaled by 30;
  solref (0.02, 1) and solimp (0.8, 0.8, 0.01) on every geom (D4RL's geom default, which its
  maze blocks inherit too); walls as D4RL's blocks (contype and conaffinity 1, margin 0.01);
  reset qpos0 (torso at z 0.75, joints 0: gym's `init_qpos` is qpos0, not the xml's numeric).
- Note: departs from D4RL: MuJoCo 3+ (here) against mujoco-py's MuJoCo 2.0, so contacts do not
  match bit for bit; solimp's two extra MuJoCo 2+ terms (0.5, 2) are MuJoCo's defaults.
- Note: the constraint solver's warm start is off, so a step is a function of (qpos, qvel,
  action) alone and `reset_to` continues a stored trajectory exactly; D4RL warm-starts (the
  difference is within the solver's tolerance).
- Note: the evaluation goal is the goal cell's centre, fixed. D4RL v2 draws it per episode as the
  centre + U(0, 1) + U(0, 0.5) per axis (`maze_env.goal_sampler`) and relabelled its datasets to
  one such draw; our datasets are relabelled to the centre.
- Not modelled: visual assets (textures, lights, the target site).
"""

from __future__ import annotations

import dataclasses
import os

import gymnasium as gym
import mujoco
import numpy as np

from activerl.tasks.base import ResettableEnv
from activerl.tasks.maze_layouts import LAYOUTS, MazeLayout
from activerl.tasks.point_mass import wall_distance

MAZE_SCALING = 4.0  # D4RL maze_size_scaling: one cell is 4 x 4
WALL_HALF_HEIGHT = 0.5 / 2 * MAZE_SCALING  # D4RL maze_height 0.5
TIMESTEP = 0.02  # D4RL ant.xml (Gymnasium: 0.01)
FRAME_SKIP = 5  # D4RL and Gymnasium: 10 Hz here
TORQUE_LIMIT = 30.0  # D4RL ant.xml motor ctrlrange, gear 1 (Gymnasium: ctrlrange 1, gear 150)
SOLIMP = (0.8, 0.8, 0.01)  # D4RL ant.xml geom default
SOLREF = (0.02, 1.0)
RESET_QPOS_NOISE = 0.1  # D4RL AntEnv.reset_model: qpos + U(-0.1, 0.1), qvel + 0.1 N(0, 1)
RESET_QVEL_NOISE = 0.1
GOAL_RADIUS = 0.5  # D4RL goal_reaching_env: success and terminal within 0.5
NQ, NV, NU = 15, 14, 8
SIM_DIM = NQ + NV
OBS_DIM = SIM_DIM  # [x, y, qpos[2:15], qvel[:14]] is the whole state
TORSO_RADIUS = 0.25  # torso_geom
# A torso sphere pressed into a wall sinks in a little (soft contacts); deeper than this is a
# state no simulation reaches, so reset_to refuses it.
WALL_PENETRATION_TOLERANCE = 0.1


@dataclasses.dataclass(frozen=True)
class AntMaze:
    """A maze2d layout at D4RL's antmaze scale, with D4RL's antmaze start and goal cells."""

    layout: MazeLayout
    start_cell: tuple[int, int]  # (row, col), D4RL's `r`
    goal_cell: tuple[int, int]  # D4RL's `g` of the *_TEST map: the evaluation goal
    horizon: int  # D4RL's max_episode_steps

    @property
    def name(self) -> str:
        return self.layout.name

    # --- coordinates: (row, col) cells, D4RL's frame (x, y), Gymnasium-Robotics' (X, Y) ---
    def cell_to_xy(self, cells) -> np.ndarray:
        """(row, col) -> D4RL (x, y) of the cell centre; fractional cells and [..., 2] arrays too."""
        c = np.asarray(cells, dtype=np.float64)
        i0, j0 = self.start_cell
        return np.stack([(c[..., 1] - j0) * MAZE_SCALING, (c[..., 0] - i0) * MAZE_SCALING], axis=-1)

    def xy_to_cell(self, xy) -> np.ndarray:
        """D4RL (x, y) -> integer (row, col) of the containing cell."""
        return np.floor(self._fractional_cell(xy) + 0.5).astype(np.int64)

    def _fractional_cell(self, xy) -> np.ndarray:
        p = np.asarray(xy, dtype=np.float64)
        i0, j0 = self.start_cell
        return np.stack([p[..., 1] / MAZE_SCALING + i0, p[..., 0] / MAZE_SCALING + j0], axis=-1)

    def to_gymnasium_robotics(self, xy) -> np.ndarray:
        """D4RL (x, y) -> Gymnasium-Robotics AntMaze (X, Y): maze centre at 0, y flipped."""
        return MAZE_SCALING * self.layout.cell_to_xy(self._fractional_cell(xy))

    def from_gymnasium_robotics(self, gr_xy) -> np.ndarray:
        """Gymnasium-Robotics AntMaze (X, Y) -> D4RL (x, y)."""
        d = self.layout.xy_to_d4rl(np.asarray(gr_xy, dtype=np.float64) / MAZE_SCALING)  # (row, col)
        return self.cell_to_xy(d)

    def wall_distance(self, xy) -> np.ndarray:
        """Distance from D4RL (x, y) to the nearest wall block (0 inside one or off the map)."""
        unit = self.layout.cell_to_xy(self._fractional_cell(xy))  # the maze2d layout's frame, scale 1
        return MAZE_SCALING * wall_distance(self.layout, unit)

    @property
    def start_xy(self) -> np.ndarray:
        return self.cell_to_xy(self.start_cell)

    @property
    def goal_xy(self) -> np.ndarray:
        return self.cell_to_xy(self.goal_cell)


ANTMAZES = {
    "umaze": AntMaze(LAYOUTS["umaze"], (1, 1), (3, 1), 700),
    "medium": AntMaze(LAYOUTS["medium"], (1, 1), (6, 6), 1000),
    "large": AntMaze(LAYOUTS["large"], (1, 1), (7, 9), 1000),
}


def antmaze(name: str) -> AntMaze:
    if name not in ANTMAZES:
        raise ValueError(f"unknown antmaze {name!r}; known: {', '.join(ANTMAZES)}")
    return ANTMAZES[name]


def build_ant_maze_model(maze: AntMaze | None) -> mujoco.MjModel:
    """D4RL's ant (10 Hz, torque 30) in `maze`'s walls, from Gymnasium's ant.xml by MjSpec edits;
    `maze` None gives the open floor (the walking ant's training env, `ant_walker_env`)."""
    spec = mujoco.MjSpec.from_file(os.path.join(os.path.dirname(gym.__file__), "envs/mujoco/assets/ant.xml"))
    spec.option.timestep = TIMESTEP
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_WARMSTART  # see the module's note
    for act in spec.actuators:
        act.gear[0] = 1.0
        act.ctrlrange = [-TORQUE_LIMIT, TORQUE_LIMIT]
    # wall cells [W, 2] (row, col) and their centres; none on the open floor
    walls = np.zeros((0, 2), np.int64) if maze is None else np.argwhere(maze.layout.walls)
    centres = np.zeros((0, 2)) if maze is None else maze.cell_to_xy(walls)
    for (i, j), (x, y) in zip(walls, centres, strict=True):
        spec.worldbody.add_geom(
            name=f"block_{i}_{j}", type=mujoco.mjtGeom.mjGEOM_BOX, pos=[x, y, WALL_HALF_HEIGHT],
            size=[MAZE_SCALING / 2, MAZE_SCALING / 2, WALL_HALF_HEIGHT],
            contype=1, conaffinity=1, rgba=[0.7, 0.5, 0.3, 1.0])
    for geom in spec.geoms:  # D4RL's geom default covers the floor, the ant and the blocks
        geom.solref = list(SOLREF)
        geom.solimp[:3] = SOLIMP
    model = spec.compile()
    if (model.nq, model.nv, model.nu) != (NQ, NV, NU):
        raise RuntimeError(f"unexpected ant model: nq={model.nq} nv={model.nv} nu={model.nu}; "
                           f"activerl expects {NQ}, {NV}, {NU}")
    return model


def flipped(qpos: np.ndarray) -> np.ndarray:
    """True where the torso's z-axis points down: 1 - 2(qx^2 + qy^2) < 0 on the unit quaternion.

    qpos: [..., >= 7] with the torso quaternion (w, x, y, z) at 3:7; written scale-free
    (w^2 + z^2 < x^2 + y^2), so a not-yet-normalised quaternion (D4RL's reset noise) counts too.
    """
    q = np.asarray(qpos, dtype=np.float64)[..., 3:7]
    return q[..., 0] ** 2 + q[..., 3] ** 2 < q[..., 1] ** 2 + q[..., 2] ** 2


def step_ant(model, data, action, label: str, t: int) -> None:
    """One policy step of the ant: `action` in [-1, 1]^8 (clipped) scaled to the +-30 torques, then
    FRAME_SKIP physics steps. A wrong shape or a non-finite action raises, naming `label` and step `t`."""
    a = np.asarray(action, dtype=np.float64)
    if a.shape != (NU,):
        raise ValueError(f"{label}: action must have shape ({NU},), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{label}: action {a.tolist()} at step {t} is not finite")
    data.ctrl[:] = TORQUE_LIMIT * np.clip(a, -1.0, 1.0)
    mujoco.mj_step(model, data, nstep=FRAME_SKIP)


class AntMazeEnv(ResettableEnv):
    """One of `ANTMAZES` with D4RL's antmaze evaluation protocol. `maze` is "umaze", "medium" or
    "large".

    minari_dataset_id: the Minari id of the task data that goes with this env, kept as
    `self.minari_dataset_id` (set by `gym.make("activerl/<task>-v0")`; no effect on the MDP).
    """

    metadata = {"render_modes": []}

    def __init__(self, maze: str = "umaze", horizon: int | None = None,
                 minari_dataset_id: str | None = None):
        self.maze_spec = antmaze(maze)
        self.maze = maze
        self.horizon = self.maze_spec.horizon if horizon is None else int(horizon)
        if self.horizon <= 0:
            raise ValueError(f"Expect `horizon` to be positive, actually: {horizon}")
        self.minari_dataset_id = minari_dataset_id
        self.model = build_ant_maze_model(self.maze_spec)
        self.data = mujoco.MjData(self.model)
        self.goal_xy = self.maze_spec.goal_xy
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(OBS_DIM,), dtype=np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(NU,), dtype=np.float32)
        self.sim_dim = SIM_DIM
        self._t = 0

    @property
    def name(self) -> str:
        return f"antmaze-{self.maze}"

    def _obs(self) -> np.ndarray:
        return np.concatenate([self.data.qpos, self.data.qvel]).astype(np.float32)

    def _info(self) -> dict:
        xy = self.data.qpos[:2]
        success = bool(np.hypot(xy[0] - self.goal_xy[0], xy[1] - self.goal_xy[1]) <= GOAL_RADIUS)
        return {"success": success, "flipped": bool(flipped(self.data.qpos))}

    def _set_state(self, sim_state: np.ndarray) -> None:
        """Exactly this state, with MuJoCo's other memory (time, last accelerations) cleared."""
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:] = sim_state[:NQ]
        self.data.qvel[:] = sim_state[NQ:]
        mujoco.mj_forward(self.model, self.data)
        self._t = 0

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if options and "sim_state" in options:
            return self.reset_to(options["sim_state"])
        qpos = self.model.qpos0.copy()
        qpos[:2] = self.maze_spec.start_xy
        qpos += self.np_random.uniform(-RESET_QPOS_NOISE, RESET_QPOS_NOISE, size=NQ)
        qvel = RESET_QVEL_NOISE * self.np_random.standard_normal(NV)
        self._set_state(np.concatenate([qpos, qvel]))
        return self._obs(), self._info()

    def check_sim_state(self, sim_state) -> np.ndarray:
        s = np.asarray(sim_state, dtype=np.float64)
        where = f"antmaze-{self.maze}: `sim_state`"
        if s.shape != (SIM_DIM,):
            raise ValueError(f"{where} must have shape ({SIM_DIM},) = [qpos ({NQ}), qvel ({NV})], "
                             f"got shape {s.shape}")
        if not np.all(np.isfinite(s)):
            bad = int(np.flatnonzero(~np.isfinite(s))[0])
            field = f"qpos[{bad}]" if bad < NQ else f"qvel[{bad - NQ}]"
            raise ValueError(f"{where} must be finite, got {field} = {s[bad]}")
        if not np.any(s[3:7]):
            raise ValueError(f"{where}: the torso quaternion qpos[3:7] is zero")
        dist = float(self.maze_spec.wall_distance(s[:2]))
        if dist < TORSO_RADIUS - WALL_PENETRATION_TOLERANCE:
            cell = tuple(int(c) for c in self.maze_spec.xy_to_cell(s[:2]))
            raise ValueError(f"{where} puts the torso (x, y) = ({s[0]:.3f}, {s[1]:.3f}) (cell {cell}) "
                             f"inside a wall: {dist:.3f} from the nearest block, under the torso "
                             f"radius {TORSO_RADIUS} less {WALL_PENETRATION_TOLERANCE}")
        return s

    def reset_to(self, sim_state) -> tuple[np.ndarray, dict]:
        self._set_state(self.check_sim_state(sim_state))
        return self._obs(), self._info()

    def sim_state(self) -> np.ndarray:
        return np.concatenate([self.data.qpos, self.data.qvel])

    def step(self, action):
        step_ant(self.model, self.data, action, f"antmaze-{self.maze}", self._t)
        self._t += 1
        info = self._info()
        reward = 1.0 if info["success"] else 0.0
        return self._obs(), reward, info["success"], self._t >= self.horizon, info

    def env_spec(self) -> gym.envs.registration.EnvSpec:
        """How Minari (and `gym.make`) rebuilds this env."""
        return gym.envs.registration.EnvSpec(
            id=f"activerl/AntMaze-{self.maze}-v0", entry_point="activerl.tasks.antmaze_env:AntMazeEnv",
            kwargs={"maze": self.maze, "horizon": self.horizon})
