"""The D4RL maze2d dataset generator, re-implemented on the PointMaze simulator.

Source: D4RL `scripts/generation/generate_maze2d_datasets.py`. One long stream: the waypoint
controller (`MazeExpert`) drives the ball towards a random target cell, N(0, 0.5^2) noise is
added to every action (D4RL's 'noisy' datasets) and the sum clipped to [-1, 1]; when the target
is reached a new random target is drawn and the stream goes on. A time-out is marked every
`horizon` steps, which splits the stream into episodes of `horizon` transitions.

Notes (departures from D4RL, each for a reason):
- D4RL kept the previous observation after a target was reached (`s` is not updated on `done`),
  so the next row repeats a state the ball had already left; here the stream is continuous:
  `next_observations[t] == observations[t + 1]` everywhere.
- D4RL's time-out counter restarted whenever a target was reached; here a time-out falls every
  `horizon` steps exactly, so every episode but the last has `horizon` transitions. As in D4RL
  a new target is also drawn at every time-out.
- Rewards are the task's: 1.0 when the position *after* the step is within 0.5 of the task goal
  (the fixed G cell), which is what the evaluation env returns. D4RL relabelled rewards on the
  state before the step.
- The random targets, waypoint jitter and action noise come from three seeded NumPy generators
  spawned from `seed`, so the same seed gives byte-identical arrays.
"""

from __future__ import annotations

import math

import numpy as np

from activerl.datasets.transitions import Transitions
from activerl.tasks.maze_expert import MazeExpert
from activerl.tasks.maze_layouts import MazeLayout
from activerl.tasks.point_mass import PointMassSim

ACTION_NOISE_STD = 0.5
GOAL_RADIUS = 0.5  # D4RL sparse reward
RESET_POSITION_NOISE = 0.1  # D4RL reset_model: uniform +-0.1 around a cell centre
RESET_VELOCITY_STD = 0.1  # D4RL reset_model: N(0, 0.1) velocity
NOISE_BLOCK = 65536  # action noise is drawn in blocks of this many steps (fixed: part of the seed's meaning)


def d4rl_reset_state(layout: MazeLayout, rng: np.random.Generator) -> np.ndarray:
    """D4RL's reset: a uniform free cell (goal included), +-0.1 position, N(0, 0.1) velocity."""
    cells = layout.free_cells
    cell = cells[int(rng.integers(len(cells)))]
    xy = layout.cell_to_xy(cell) + rng.uniform(-RESET_POSITION_NOISE, RESET_POSITION_NOISE, size=2)
    vel = rng.normal(0.0, RESET_VELOCITY_STD, size=2)
    return np.concatenate([xy, vel]).astype(np.float64)


def generate_maze2d(layout: MazeLayout, num_samples: int, seed: int, horizon: int,
                    progress: bool = True, action_noise_std: float = ACTION_NOISE_STD,
                    sim: PointMassSim | None = None) -> Transitions:
    """`num_samples` transitions of the noisy waypoint controller, one stream.

    Episode ids count time-outs (episode k = transitions [k * horizon, (k + 1) * horizon)); the
    last, possibly shorter, episode ends with `timeouts` True too, so every episode is closed.
    `sim_states[t]` is the exact simulator state (float64) at `observations[t]`.
    """
    if num_samples <= 0:
        raise ValueError(f"Expect `num_samples` to be positive, actually: {num_samples}")
    if horizon <= 0:
        raise ValueError(f"Expect `horizon` to be positive, actually: {horizon}")
    start_rng, target_rng, jitter_rng, noise_rng = (
        np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(4))
    sim = PointMassSim(layout) if sim is None else sim
    expert = MazeExpert(layout, rng=jitter_rng)
    free_cells = layout.free_cells
    gx, gy = (float(v) for v in layout.cell_to_xy(layout.goal_cell))

    states = np.empty((num_samples + 1, 4), np.float64)  # row t: state before step t
    actions = np.empty((num_samples, 2), np.float32)
    rewards = np.empty(num_samples, np.float32)
    timeouts = np.zeros(num_samples, bool)

    sim.set_state(d4rl_reset_state(layout, start_rng))
    target = free_cells[int(target_rng.integers(len(free_cells)))]
    qpos, qvel = sim.data.qpos, sim.data.qvel
    noise = np.empty((0, 2))
    bar = _progress(progress, num_samples, layout.name)
    for t in range(num_samples):
        k = t % NOISE_BLOCK
        if k == 0:
            noise = noise_rng.normal(0.0, action_noise_std, size=(NOISE_BLOCK, 2))
            if bar is not None and t:
                bar.advance(NOISE_BLOCK)
        x, y, vx, vy = float(qpos[0]), float(qpos[1]), float(qvel[0]), float(qvel[1])
        states[t, 0], states[t, 1], states[t, 2], states[t, 3] = x, y, vx, vy
        ax, ay, reached = expert.step(x, y, vx, vy, target)
        if reached:
            target = free_cells[int(target_rng.integers(len(free_cells)))]
            ax, ay, _ = expert.step(x, y, vx, vy, target)
        ax = min(max(ax + noise[k, 0], -1.0), 1.0)
        ay = min(max(ay + noise[k, 1], -1.0), 1.0)
        actions[t, 0], actions[t, 1] = ax, ay
        sim.step(actions[t])  # the stored float32 action, so replaying a row is exact
        rewards[t] = 1.0 if math.hypot(float(qpos[0]) - gx, float(qpos[1]) - gy) <= GOAL_RADIUS else 0.0
        if (t + 1) % horizon == 0:
            timeouts[t] = True
            target = free_cells[int(target_rng.integers(len(free_cells)))]
    states[num_samples, :2] = qpos
    states[num_samples, 2:] = qvel
    if bar is not None:
        bar.advance(num_samples - (num_samples - 1) // NOISE_BLOCK * NOISE_BLOCK)
        bar.stop()
    timeouts[-1] = True
    observations = states.astype(np.float32)
    return Transitions(
        observations=observations[:-1],
        actions=actions,
        rewards=rewards,
        next_observations=observations[1:],
        terminals=np.zeros(num_samples, bool),
        timeouts=timeouts,
        episode_ids=np.arange(num_samples, dtype=np.int64) // horizon,
        sim_states=states[:-1].copy(),
        source=f"<generated maze2d-{layout.name}, {num_samples} samples, seed {seed}>",
    )


class _Bar:
    def __init__(self, total: int, name: str):
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeRemainingColumn

        self._progress = Progress("[progress.description]{task.description}", BarColumn(),
                                  MofNCompleteColumn(), TimeRemainingColumn())
        self._task = self._progress.add_task(f"maze2d-{name}", total=total)
        self._progress.start()

    def advance(self, n: int) -> None:
        self._progress.advance(self._task, n)

    def stop(self) -> None:
        self._progress.stop()


def _progress(enabled: bool, total: int, name: str) -> _Bar | None:
    return _Bar(total, name) if enabled else None
