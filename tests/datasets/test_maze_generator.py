"""The D4RL-style generator: reproducible, D4RL's stream layout, and exactly replayable."""

from __future__ import annotations

import numpy as np

from activerl.datasets.minari_io import transitions_digest
from activerl.tasks.maze2d import Maze2dEnv
from activerl.tasks.maze_generator import generate_maze2d
from activerl.tasks.maze_layouts import LAYOUTS
from activerl.tasks.point_mass import ball_in_wall


def test_same_seed_same_bytes_other_seed_other_data(medium_stream):
    again = generate_maze2d(LAYOUTS["medium"], 20_000, seed=0, horizon=600, progress=False)
    for field in ("observations", "actions", "rewards", "next_observations", "terminals", "timeouts",
                  "episode_ids", "sim_states"):
        assert getattr(again, field).tobytes() == getattr(medium_stream, field).tobytes(), field
    other = generate_maze2d(LAYOUTS["medium"], 20_000, seed=1, horizon=600, progress=False)
    assert transitions_digest(other) != transitions_digest(medium_stream)


def test_stream_layout(medium_stream):
    t = medium_stream
    n = len(t)
    assert n == 20_000 and t.observations.dtype == np.float32 and t.sim_states.dtype == np.float64
    # one continuous stream: each next observation is the following observation
    np.testing.assert_array_equal(t.next_observations[:-1], t.observations[1:])
    np.testing.assert_array_equal(t.sim_states.astype(np.float32), t.observations)
    # a time-out every 600 steps (and at the end), never a terminal
    assert np.array_equal(np.flatnonzero(t.timeouts), np.r_[np.arange(599, n, 600), n - 1])
    assert not t.terminals.any()
    np.testing.assert_array_equal(t.episode_ids, np.arange(n) // 600)
    assert np.all(np.abs(t.actions) <= 1.0)
    assert 0.3 < np.mean(np.abs(t.actions) == 1.0) < 0.95  # N(0, 0.5^2) noise saturates often
    assert not ball_in_wall(LAYOUTS["medium"], t.observations[:, :2]).any()
    # the stream explores: it visits every free cell of the maze
    cells = {tuple(c) for c in LAYOUTS["medium"].xy_to_cell(t.observations[:, :2])}
    assert cells == set(LAYOUTS["medium"].free_cells)


def test_rewards_are_the_task_reward_after_the_step(medium_stream):
    t = medium_stream
    goal = LAYOUTS["medium"].cell_to_xy(LAYOUTS["medium"].goal_cell)
    expected = (np.linalg.norm(t.next_observations[:, :2] - goal, axis=1) <= 0.5).astype(np.float32)
    np.testing.assert_array_equal(t.rewards, expected)
    assert t.rewards.sum() > 0


def test_dataset_transitions_replay_with_reset_to(medium_stream):
    t = medium_stream
    env = Maze2dEnv("medium")
    rows = np.random.default_rng(0).choice(len(t), 300, replace=False)
    errors = []
    for i in rows:
        env.reset_to(t.sim_states[i])
        obs, reward, _, _, _ = env.step(t.actions[i])
        errors.append(np.abs(obs - t.next_observations[i]).max())
        assert reward == t.rewards[i]
    # exact: the stream steps the stored float32 action, and reset_to clears MuJoCo's warm start
    assert max(errors) == 0.0
