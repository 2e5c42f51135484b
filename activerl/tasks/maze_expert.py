"""D4RL's maze2d waypoint controller, re-implemented: Q-iteration on the cell grid gives a
path of waypoints to the target cell, and a PD controller drives the ball along it.

Source: D4RL `d4rl/pointmaze/waypoint_controller.py` and `q_iteration.py` (Fu et al., 2020).
What it does, in order:
- Plan (on a new target): Q-iteration, 50 iterations, discount 0.99, on the grid of cells with
  actions {stay, up, down, left, right} (a move into a wall stays put) and reward 1 for arriving
  at the target cell. The greedy rollout from the ball's cell (at most 100 moves) gives the cells
  to visit; every cell but the target is jittered by -U(0, 0.2) in D4RL (row, col) coordinates.
- Act: `clip(10 * (waypoint - position) - 1 * velocity, -1, 1)`. A waypoint counts as reached
  within 0.1 of it with a "speed" below 0.1, and the next one is taken; once the ball is within
  0.1 of the target cell's centre with that speed below 0.1 the target is reached (and held).
  Note: as in D4RL's code, that "speed" is the displacement since the previous control step
  (`_waypoint_prev_loc - location`, about |v| * 0.01), not |v|: waypoints are passed without
  stopping. After a replan the previous location is the start cell's centre, as in D4RL.
Note: D4RL indexes the next waypoint past the end of the list if the ball drifts off a reached
target; here the index stops at the last waypoint (the target).
"""

from __future__ import annotations

import functools
import math

import numpy as np

from activerl.tasks.maze_layouts import MazeLayout

P_GAIN = 10.0
D_GAIN = -1.0
SOLVE_THRESHOLD = 0.1  # distance to a waypoint
VELOCITY_THRESHOLD = 0.1  # per-step displacement below which a waypoint counts as reached
Q_ITERATIONS = 50
Q_DISCOUNT = 0.99
MAX_PATH_LENGTH = 100
WAYPOINT_JITTER = 0.2

# (d_row, d_col) of the grid actions: stay, up, down, left, right
_MOVES = ((0, 0), (-1, 0), (1, 0), (0, -1), (0, 1))


@functools.lru_cache(maxsize=256)
def q_iteration(layout: MazeLayout, target_cell: tuple[int, int], iterations: int = Q_ITERATIONS,
                discount: float = Q_DISCOUNT) -> tuple[np.ndarray, np.ndarray]:
    """Q-values on the cell grid: returns (q [S, A], next_state [S, A]) with S = nrows * ncols."""
    walls = layout.walls
    nrows, ncols = walls.shape
    n_states = nrows * ncols
    next_state = np.zeros((n_states, len(_MOVES)), np.int64)
    for i in range(nrows):
        for j in range(ncols):
            for a, (di, dj) in enumerate(_MOVES):
                ni, nj = i + di, j + dj
                blocked = not (0 <= ni < nrows and 0 <= nj < ncols) or walls[ni, nj]
                next_state[i * ncols + j, a] = i * ncols + j if blocked else ni * ncols + nj
    goal = target_cell[0] * ncols + target_cell[1]
    reward = (next_state == goal).astype(np.float64)  # [S, A]
    q = np.zeros((n_states, len(_MOVES)))
    for _ in range(iterations):
        q = reward + discount * q.max(axis=1)[next_state]
    return q, next_state


def plan_cells(layout: MazeLayout, start_cell: tuple[int, int], target_cell: tuple[int, int]) -> list:
    """Greedy path of cells from start to target (start excluded, target included)."""
    for name, cell in (("start_cell", start_cell), ("target_cell", target_cell)):
        i, j = cell
        if not (0 <= i < layout.shape[0] and 0 <= j < layout.shape[1]) or layout.walls[i, j]:
            raise ValueError(f"maze {layout.name}: `{name}` {cell} is not a free cell")
    ncols = layout.shape[1]
    q, next_state = q_iteration(layout, target_cell)
    goal = target_cell[0] * ncols + target_cell[1]
    s = start_cell[0] * ncols + start_cell[1]
    path = []
    if s == goal:
        return [tuple(target_cell)]
    for _ in range(MAX_PATH_LENGTH):
        s = int(next_state[s, int(np.argmax(q[s]))])
        path.append((s // ncols, s % ncols))
        if s == goal:
            return path
    raise RuntimeError(f"maze {layout.name}: no path from {start_cell} to {target_cell} "
                       f"within {MAX_PATH_LENGTH} moves")


class MazeExpert:
    """The waypoint controller. Stateful: it replans when the target cell changes (as D4RL)
    or after `reset()`; call `reset()` at the start of every evaluation episode.

    rng: draws the waypoint jitter (D4RL used the global NumPy RNG); seeded -> reproducible.
    """

    def __init__(self, layout: MazeLayout, rng: np.random.Generator | None = None,
                 waypoint_jitter: float = WAYPOINT_JITTER):
        self.layout = layout
        self.rng = np.random.default_rng(0) if rng is None else rng
        self.waypoint_jitter = float(waypoint_jitter)
        self.reset()

    def reset(self) -> None:
        self._target_cell: tuple[int, int] | None = None
        self._waypoints: list[tuple[float, float]] = []
        self._index = 0
        self._target_xy = (0.0, 0.0)
        self._prev_xy = (0.0, 0.0)

    def _new_target(self, x: float, y: float, target_cell: tuple[int, int]) -> None:
        start = tuple(int(v) for v in self.layout.xy_to_cell((x, y)))
        cells = plan_cells(self.layout, start, target_cell)
        waypoints = []
        for cell in cells[:-1]:
            jitter = self.rng.uniform(size=2) * self.waypoint_jitter
            wx, wy = self.layout.d4rl_to_xy(np.asarray(cell, np.float64) - jitter)
            waypoints.append((float(wx), float(wy)))
        tx, ty = self.layout.cell_to_xy(target_cell)
        waypoints.append((float(tx), float(ty)))
        self._waypoints = waypoints
        self._index = 0
        self._target_cell = target_cell
        self._target_xy = (float(tx), float(ty))
        sx, sy = self.layout.cell_to_xy(start)
        self._prev_xy = (float(sx), float(sy))

    def step(self, x: float, y: float, vx: float, vy: float,
             target_cell: tuple[int, int]) -> tuple[float, float, bool]:
        """One control: (ax, ay, target_reached), all plain floats (the generator's hot loop)."""
        target_cell = (int(target_cell[0]), int(target_cell[1]))
        if target_cell != self._target_cell:
            self._new_target(x, y, target_cell)
        speed = math.hypot(self._prev_xy[0] - x, self._prev_xy[1] - y)
        tx, ty = self._target_xy
        solved = math.hypot(x - tx, y - ty) < SOLVE_THRESHOLD and speed < VELOCITY_THRESHOLD
        wx, wy = (tx, ty) if solved else self._waypoints[self._index]
        ax = P_GAIN * (wx - x) + D_GAIN * vx
        ay = P_GAIN * (wy - y) + D_GAIN * vy
        if (not solved and math.hypot(x - wx, y - wy) < SOLVE_THRESHOLD and speed < VELOCITY_THRESHOLD
                and self._index < len(self._waypoints) - 1):
            self._index += 1
        self._prev_xy = (x, y)
        return min(max(ax, -1.0), 1.0), min(max(ay, -1.0), 1.0), solved

    def act(self, obs, target_cell: tuple[int, int] | None = None) -> np.ndarray:
        """Action for observation [x, y, vx, vy] towards `target_cell` (default: the maze's goal)."""
        o = np.asarray(obs, dtype=np.float64)
        if o.shape != (4,):
            raise ValueError(f"MazeExpert.act expects an observation of shape (4,), got {o.shape}")
        cell = self.layout.goal_cell if target_cell is None else target_cell
        ax, ay, _ = self.step(float(o[0]), float(o[1]), float(o[2]), float(o[3]), cell)
        return np.array([ax, ay], np.float32)
