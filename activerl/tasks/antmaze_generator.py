"""D4RL-style AntMaze data: the walking ant driven through the maze by a breadth-first planner.

As D4RL's `generate_ant_maze_datasets.py` (Fu et al., 2020), on our ant (`antmaze_env`) and
controller (`ant_controller.AntWaypointController`, the shipped `ant-walker` policy):
- Each episode has a start and a commanded goal (below); the ant starts at the start cell's centre
  + U(-START_JITTER, START_JITTER) per axis, with D4RL's reset noise on every other joint.
- Every step the planner takes the ant's cell, the next cell on a shortest path to the goal cell
  (breadth-first distances on the free cells, 4-neighbour moves; ties go to the first of
  up, down, left, right), and walks towards its centre + a jitter drawn once per (episode, cell)
  from U(-WAYPOINT_JITTER, WAYPOINT_JITTER) per axis (D4RL: a uniform offset on each waypoint);
  in the goal cell the waypoint is the goal itself. The ant keeps walking until the horizon
  (D4RL discards the ant's own `done`), so it hovers at its goal once there.
- Action: the controller's mean action + N(0, ACTION_NOISE^2) per joint, clipped to [-1, 1]
  (D4RL's `--noisy`: sigma 0.2).
- An episode ends at `DATA_HORIZON` (1,000) steps, or when the ant flips (torso z-axis down,
  `antmaze_env.flipped`): the step that flips it is not kept, and the episode's last kept row is a
  truncation (`timeouts`), never a terminal. The flip count is recorded.
- Rewards and terminals are relabelled to the task's evaluation goal, as D4RL's
  `relabel_antmaze_rewards.py`: both are 1 on a row whose next (x, y) is within `GOAL_RADIUS` (0.5)
  of it, else 0. The episode goes on after such a row (a terminal cuts bootstrapping, not the data:
  episodes are told apart by `episode_ids`).

Starts and goals by variant (D4RL's dataset names):
- `umaze` (antmaze-umaze): every episode from the maze's start cell to its goal cell.
- `diverse`: as D4RL's generator, the goal cell is drawn from the map's marked goal cells if it has
  any, else uniformly over the free cells, and the start cell uniformly over the free cells, not the
  goal's. D4RL's umaze map marks one goal cell, the evaluation goal's (`DIVERSE_AT_EVALUATION_GOAL`): its
  umaze-diverse data are random starts all walking to the one goal (hence its BC near 54 there,
  against 0 on medium and large); the medium and large diverse maps mark none.
- `play`: a (start, goal) pair uniform over `PLAY_PAIRS[maze]`, a fixed hand-picked list (D4RL's
  play data used hand-picked starts and goals; its lists are not published, these are ours: dead
  ends and corners of each maze, the evaluation goal among them). D4RL's play files are named
  `multistart_True`, which in its script means random starts with goals from the map's marked
  cells; we follow the D4RL paper's words (hand-picked starts and goals) and the issue's.
The commanded goal is the goal cell's centre + U(-GOAL_JITTER, GOAL_JITTER) per axis (the umaze
variant's too), so the ant is asked to reach every part of its goal cell.

Episode k draws everything from `np.random.default_rng([seed, k])`, so it depends on the seed and k
alone; the episodes run in shards (`activerl.datasets.episode_shards`: resumable, parallel) and the
dataset is the first `num_samples` rows, the last episode cut with a timeout.
"""

from __future__ import annotations

import functools
import os

import numpy as np

from activerl.datasets.episode_shards import (
    ROW_FIELDS,  # noqa: F401  (the fields `run_episodes` returns, named here for the tests)
    OutcomeTally,
    checked_episodes_per_shard,
    empty_rows,
    generate_in_shards,
    write_shard,
)
from activerl.datasets.transitions import Transitions
from activerl.tasks.ant_controller import AntWaypointController
from activerl.tasks.antmaze_env import GOAL_RADIUS, NU, OBS_DIM, SIM_DIM, AntMaze, AntMazeEnv, antmaze
from activerl.tasks.behavior_policy import BehaviorPolicy

GENERATOR_VERSION = 1  # bump when the generator's output for a seed changes
# (maze, variant): the version where that data alone changed since GENERATOR_VERSION was set, so the
# other stored datasets stay valid. 2: umaze-diverse's goals in the evaluation goal cell (before,
# uniform over the free cells: 5.9% rows with reward and an IQL scoring 1.0 where the paper has 56).
VARIANT_REVISIONS = {("umaze", "diverse"): 2}
VARIANTS = ("umaze", "diverse", "play")
DATA_HORIZON = 1000  # D4RL's generator: 1,000-step episodes in every maze
ACTION_NOISE = 0.2  # D4RL --noisy
START_JITTER = 0.5
GOAL_JITTER = 0.5
WAYPOINT_JITTER = 0.5
SHARD_EPISODES = 20  # 20,000 rows, ~2-3 minutes on one core: what a kill can lose per worker
# (start cell, goal cell) pairs of the `play` variant, (row, col) on `maze_layouts.LAYOUTS`
PLAY_PAIRS = {
    "medium": (((1, 1), (6, 6)), ((1, 6), (6, 1)), ((6, 1), (1, 6)), ((4, 1), (2, 5)),
               ((2, 5), (5, 1)), ((6, 6), (1, 2)), ((5, 6), (4, 1)), ((1, 2), (6, 5))),
    "large": (((1, 1), (7, 9)), ((1, 10), (7, 1)), ((7, 1), (1, 10)), ((3, 1), (5, 10)),
              ((5, 10), (7, 4)), ((7, 10), (1, 4)), ((1, 6), (7, 5)), ((7, 4), (3, 9))),
}
# the mazes whose `diverse` goals are all in the evaluation goal's cell: D4RL's U_MAZE marks that cell
# alone as a goal (`g`); the other mazes' diverse goals are any free cell
DIVERSE_AT_EVALUATION_GOAL = frozenset({"umaze"})
# up, down, left, right in (row, col)
_MOVES = ((-1, 0), (1, 0), (0, -1), (0, 1))


def bfs_distances(maze: AntMaze, goal_cell: tuple[int, int]) -> np.ndarray:
    """Moves from every cell to `goal_cell` on the free cells ([rows, cols]; -1 on walls and cells
    that cannot reach it)."""
    walls = maze.layout.walls
    if walls[goal_cell]:
        raise ValueError(f"antmaze-{maze.name}: goal cell {goal_cell} is a wall")
    dist = np.full(walls.shape, -1, np.int64)
    dist[goal_cell] = 0
    frontier = [goal_cell]
    while frontier:
        nxt = []
        for i, j in frontier:
            for di, dj in _MOVES:
                c = (i + di, j + dj)
                if 0 <= c[0] < walls.shape[0] and 0 <= c[1] < walls.shape[1] and not walls[c] and dist[c] < 0:
                    dist[c] = dist[i, j] + 1
                    nxt.append(c)
        frontier = nxt
    return dist


class WaypointPlanner:
    """The next waypoint towards one goal: the next cell's centre (jittered once per cell) on a
    shortest path, or the goal in the goal cell."""

    def __init__(self, maze: AntMaze, goal_cell: tuple[int, int], goal_xy: np.ndarray,
                 rng: np.random.Generator):
        self.maze, self.goal_cell, self.goal_xy, self.rng = maze, tuple(goal_cell), np.asarray(goal_xy), rng
        self.dist = bfs_distances(maze, self.goal_cell)
        self._jitter: dict[tuple[int, int], np.ndarray] = {}
        self._last: tuple[int, int] | None = None

    def next_cell(self, cell: tuple[int, int]) -> tuple[int, int]:
        i, j = cell
        best = None
        for di, dj in _MOVES:
            c = (i + di, j + dj)
            if 0 <= c[0] < self.dist.shape[0] and 0 <= c[1] < self.dist.shape[1] and self.dist[c] >= 0:
                if best is None or self.dist[c] < self.dist[best]:
                    best = c
        if best is None:
            raise ValueError(f"antmaze-{self.maze.name}: cell {cell} has no free neighbour on a path to "
                             f"{self.goal_cell}")
        return best

    def waypoint(self, xy: np.ndarray) -> np.ndarray:
        cell = tuple(int(c) for c in self.maze.xy_to_cell(xy))
        inside = 0 <= cell[0] < self.dist.shape[0] and 0 <= cell[1] < self.dist.shape[1]
        if not inside or self.dist[cell] < 0:  # the torso over a wall's edge: keep the last cell
            if self._last is None:
                raise ValueError(f"antmaze-{self.maze.name}: the ant at {np.round(xy, 3).tolist()} is in no "
                                 f"free cell")
            cell = self._last
        self._last = cell
        if cell == self.goal_cell:
            return self.goal_xy
        nxt = self.next_cell(cell)
        if nxt not in self._jitter:
            self._jitter[nxt] = self.rng.uniform(-WAYPOINT_JITTER, WAYPOINT_JITTER, size=2)
        if nxt == self.goal_cell:
            return self.goal_xy
        return self.maze.cell_to_xy(nxt) + self._jitter[nxt]


def episode_cells(maze: AntMaze, variant: str, rng: np.random.Generator) -> tuple[tuple, tuple]:
    """(start cell, goal cell) of one episode of `variant` (module docstring)."""
    if variant == "umaze":
        return maze.start_cell, maze.goal_cell
    if variant == "diverse":
        free = [tuple(c) for c in maze.layout.free_cells]
        goals = [tuple(maze.goal_cell)] if maze.name in DIVERSE_AT_EVALUATION_GOAL else free
        goal = goals[int(rng.integers(len(goals)))]
        starts = [c for c in free if c != goal]
        return starts[int(rng.integers(len(starts)))], goal
    if variant == "play":
        pairs = PLAY_PAIRS[maze.name]
        start, goal = pairs[int(rng.integers(len(pairs)))]
        return start, goal
    raise ValueError(f"unknown antmaze data variant {variant!r}; known: {', '.join(VARIANTS)}")


def generator_version(maze: str, variant: str) -> int:
    """The version of the generator's output for this maze and variant (`VARIANT_REVISIONS`)."""
    return VARIANT_REVISIONS.get((maze, variant), GENERATOR_VERSION)


def check_variant(maze: str, variant: str) -> None:
    if variant not in VARIANTS:
        raise ValueError(f"unknown antmaze data variant {variant!r}; known: {', '.join(VARIANTS)}")
    if variant == "umaze" and maze != "umaze":
        raise ValueError(f"the `umaze` data variant (fixed start and goal) is the umaze's; "
                         f"antmaze-{maze} has `play` and `diverse`")
    if variant == "play" and maze not in PLAY_PAIRS:
        raise ValueError(f"antmaze-{maze} has no `play` starts and goals; mazes with them: "
                         f"{', '.join(PLAY_PAIRS)}")


def _rows(n: int) -> dict[str, np.ndarray]:
    return empty_rows(n, OBS_DIM, NU, SIM_DIM)


def run_episodes(env: AntMazeEnv, controller: AntWaypointController, variant: str, seed: int,
                 first: int, count: int, horizon: int = DATA_HORIZON) -> dict[str, np.ndarray]:
    """Episodes first .. first + count - 1: their rows (`ROW_FIELDS`, rewards and terminals relabelled
    to `env.goal_xy`), with `lengths` and `outcomes` ("reached" if the ant came within GOAL_RADIUS
    of its commanded goal, else "flipped" or "missed") per episode."""
    maze = env.maze_spec
    rows = _rows(count * horizon)
    lengths, outcomes = [], []
    kept = 0
    for k in range(first, first + count):
        rng = np.random.default_rng([seed, k])
        start_cell, goal_cell = episode_cells(maze, variant, rng)
        goal_xy = maze.cell_to_xy(goal_cell) + rng.uniform(-GOAL_JITTER, GOAL_JITTER, size=2)
        planner = WaypointPlanner(maze, goal_cell, goal_xy, rng)
        env.reset(seed=int(rng.integers(2**31)))
        sim = env.sim_state()
        sim[:2] = maze.cell_to_xy(start_cell) + rng.uniform(-START_JITTER, START_JITTER, size=2)
        obs, _ = env.reset_to(sim)
        reached, ended = False, "missed"
        t = kept
        for t in range(kept, kept + horizon):
            action = controller.act(obs[None], planner.waypoint(obs[:2].astype(np.float64)))[0]
            action = np.clip(action + ACTION_NOISE * rng.standard_normal(NU), -1.0, 1.0)
            sim = env.sim_state()
            next_obs, _, _, _, info = env.step(action)
            if info["flipped"]:  # not kept: the data holds no flipped ant
                ended = "flipped"
                t -= 1
                break
            rows["observations"][t], rows["sim_states"][t] = obs, sim
            rows["actions"][t], rows["next_observations"][t] = action, next_obs
            reached = reached or bool(np.hypot(*(next_obs[:2] - goal_xy)) <= GOAL_RADIUS)
            obs = next_obs
        if t < kept:  # flipped at its first step: an empty episode
            lengths.append(0)
            outcomes.append(ended)
            continue
        rows["timeouts"][t] = True
        lengths.append(t + 1 - kept)
        outcomes.append("reached" if reached else ended)
        kept = t + 1
    out = {f: a[:kept] for f, a in rows.items()}
    hit = np.hypot(*(out["next_observations"][:, :2].astype(np.float64) - env.goal_xy).T) <= GOAL_RADIUS
    out["rewards"] = hit.astype(np.float32)
    out["terminals"] = hit
    return {**out, "lengths": np.array(lengths, np.int64), "outcomes": np.array(outcomes)}


def generate_shard(index: int, maze: str, variant: str, seed: int, episodes_per_shard: int, work_dir: str,
                   policy: BehaviorPolicy | None = None, horizon: int = DATA_HORIZON
                   ) -> tuple[int, np.ndarray, list[str]]:
    """Shard `index` in a fresh env, written to the work dir; `policy` None: the shipped walker."""
    controller = AntWaypointController.shipped() if policy is None else AntWaypointController(policy)
    arrays = run_episodes(AntMazeEnv(maze), controller, variant, seed, index * episodes_per_shard,
                          episodes_per_shard, horizon)
    return write_shard(work_dir, index, arrays)


def generate_antmaze(maze: str, variant: str, num_samples: int, seed: int, progress=None, workers: int = 1,
                     work_dir: str | os.PathLike | None = None, episodes_per_shard: int | None = None,
                     policy: BehaviorPolicy | None = None, horizon: int = DATA_HORIZON
                     ) -> tuple[Transitions, dict]:
    """`num_samples` transitions of `variant` in antmaze-`maze`, and a summary of the episodes kept
    (the cut last one included): {"episodes", "outcomes", "reached_share", "flip_share",
    "reward_share"} (reward_share: the share of rows with reward 1).

    policy: the walking ant (default the shipped `ant-walker`); horizon: steps per episode;
    progress: an `activerl.progress` reporter or None; workers: processes running shards; work_dir:
    where the shards are kept and found when resuming (default a temporary directory, removed).
    The arrays do not depend on `workers`, `work_dir` or `episodes_per_shard`. More than one worker
    spawns processes, which import the caller's `__main__`: a script needs a `__main__` guard.
    """
    antmaze(maze)  # a clear error for an unknown maze
    check_variant(maze, variant)
    episodes_per_shard = checked_episodes_per_shard(num_samples, workers, horizon, episodes_per_shard,
                                                    SHARD_EPISODES)
    tally = OutcomeTally(num_samples, progress)
    run_shard = functools.partial(generate_shard, maze=maze, variant=variant, seed=seed,
                                  episodes_per_shard=episodes_per_shard, policy=policy, horizon=horizon)
    # what the shards depend on (shards made otherwise are removed)
    settings = {"generator_version": generator_version(maze, variant), "maze": maze, "variant": variant,
                "seed": seed, "episodes_per_shard": episodes_per_shard, "horizon": horizon}
    out = generate_in_shards(
        tally, run_shard, work_dir, settings, episodes_per_shard, _rows, workers,
        f"generating antmaze-{maze} {variant} data ({workers} worker{'s' if workers > 1 else ''})",
        f"antmaze-{maze} {variant} data", temp_prefix="antmaze-shards-")
    t = Transitions(**out, source=f"<generated antmaze-{maze} {variant}, {num_samples} samples, seed {seed}>")
    n = max(tally.episodes, 1)
    summary = {"episodes": tally.episodes, "outcomes": dict(sorted(tally.outcomes.items())),
               "reached_share": tally.outcomes.get("reached", 0) / n,
               "flip_share": tally.outcomes.get("flipped", 0) / n,
               "reward_share": float(t.rewards.mean())}
    return t, summary
