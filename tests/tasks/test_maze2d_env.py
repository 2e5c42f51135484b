"""Maze2dEnv: Gymnasium API, exact reset_to, D4RL's reset and reward, PointEnv equivalence."""

from __future__ import annotations

import warnings

import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from activerl.tasks import get_task, task_names
from activerl.tasks.maze2d import HORIZONS, Maze2dEnv
from activerl.tasks.maze_layouts import LAYOUTS
from activerl.tasks.point_mass import VELOCITY_LIMIT

MAZES = ("umaze", "medium", "large")


@pytest.fixture(scope="module")
def envs():
    return {m: Maze2dEnv(m) for m in MAZES}


@pytest.mark.parametrize("name", task_names())
def test_check_env_on_every_task(name):
    env = get_task(name).make_env()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # check_env reports problems as warnings
        # velocities are unbounded in the MDP (the clip acts before the step), so the Box is too
        warnings.filterwarnings("ignore", message=".*infinity.*")
        if name.startswith("go1-"):  # legged_gym's action scale: offsets in +-4, targets 0.25 a
            warnings.filterwarnings("ignore", message=".*symmetric and normalized space.*")
        check_env(env, skip_render_check=True)


@pytest.mark.parametrize("maze", MAZES)
def test_spaces_reward_and_horizon(envs, maze):
    env = envs[maze]
    assert env.observation_space.shape == (4,) and env.observation_space.dtype == np.float32
    assert env.action_space.shape == (2,)
    assert np.all(env.action_space.low == -1) and np.all(env.action_space.high == 1)
    gx, gy = env.goal_xy
    obs, _ = env.reset_to(np.array([gx, gy, 0.0, 0.0]))
    n, total = 0, 0.0
    truncated = False
    while not truncated:
        obs, r, terminated, truncated, _ = env.step(np.zeros(2))
        assert terminated is False
        total += r
        n += 1
    assert n == HORIZONS[maze]
    assert total == HORIZONS[maze]  # a ball resting on the goal is rewarded every step
    # far from the goal: no reward
    far = max(LAYOUTS[maze].free_cells, key=lambda c: np.hypot(*(LAYOUTS[maze].cell_to_xy(c) - env.goal_xy)))
    env.reset_to(np.concatenate([LAYOUTS[maze].cell_to_xy(far), [0.0, 0.0]]))
    assert env.step(np.zeros(2))[1] == 0.0


def _independent_step(model, state, action):
    """One PointEnv step on a fresh MjData: clip velocity, clip action, mj_step."""
    data = mujoco.MjData(model)
    data.qpos[:] = state[:2]
    data.qvel[:] = np.clip(state[2:], -VELOCITY_LIMIT, VELOCITY_LIMIT)
    mujoco.mj_forward(model, data)
    data.ctrl[:] = np.clip(action, -1, 1)
    mujoco.mj_step(model, data)
    return np.concatenate([data.qpos, data.qvel]).astype(np.float32)


@pytest.mark.parametrize("maze", MAZES)
def test_reset_to_is_exact_after_any_history(envs, maze):
    env = envs[maze]
    rng = np.random.default_rng(1)
    layout = LAYOUTS[maze]
    cells = layout.free_cells
    for k in range(20):
        # states anywhere in a free cell (some touching walls), fast velocities included
        xy = layout.cell_to_xy(cells[k % len(cells)]) + rng.uniform(-0.38, 0.38, size=2)
        state = np.concatenate([xy, rng.normal(0, 3, size=2)])
        action = rng.uniform(-1.5, 1.5, size=2)
        env.reset(seed=k)
        for _ in range(int(rng.integers(0, 30))):  # a different history before each reset_to
            env.step(rng.uniform(-1, 1, size=2))
        obs0, _ = env.reset_to(state)
        np.testing.assert_array_equal(obs0, state.astype(np.float32))
        np.testing.assert_array_equal(env.sim_state(), state)
        obs1 = env.step(action)[0]
        np.testing.assert_array_equal(obs1, _independent_step(env.sim.model, state, action))


def test_step_matches_gymnasium_robotics_point_env():
    from gymnasium_robotics.envs.maze.point_maze import PointMazeEnv

    layout = LAYOUTS["medium"]
    ref = PointMazeEnv(maze_map=layout.maze_map(), continuing_task=True).point_env
    ours = Maze2dEnv("medium")
    rng = np.random.default_rng(0)
    ref.reset(seed=0)
    state = np.array([-1.5, 2.5, 0.0, 0.0])
    ref.set_state(state[:2], state[2:])
    ours.reset_to(state)
    for _ in range(400):  # long enough to hit walls and the velocity clip
        a = rng.uniform(-1.2, 1.2, size=2)
        r_obs = ref.step(a)[0]
        o_obs = ours.step(a)[0]
        np.testing.assert_array_equal(o_obs, r_obs.astype(np.float32))
        np.testing.assert_array_equal(ours.sim_state(), np.concatenate([ref.data.qpos, ref.data.qvel]))


def test_reset_to_restarts_the_time_limit(envs):
    env = envs["umaze"]
    state = np.concatenate([LAYOUTS["umaze"].cell_to_xy((3, 1)), [0.0, 0.0]])
    env.reset_to(state)
    for _ in range(HORIZONS["umaze"] - 1):
        assert not env.step(np.zeros(2))[3]
    env.reset_to(state)
    flags = [env.step(np.zeros(2))[3] for _ in range(HORIZONS["umaze"])]
    assert not any(flags[:-1]) and flags[-1]


@pytest.mark.parametrize("bad, match", [
    (np.zeros(3), "shape"),
    (np.zeros((2, 2)), "shape"),
    (np.array([0.0, np.nan, 0.0, 0.0]), "finite"),
    (np.array([-2.0, 2.0, 0.0, 0.0]), "wall"),  # umaze cell (0, 0): outer wall
    (np.array([-1.0, 0.0, 0.0, 0.0]), "wall"),  # umaze cell (2, 1): inner wall
    (np.array([-1.0, 0.53, 0.0, 0.0]), "wall"),  # centre in free (1, 1), ball 0.07 deep in (2, 1)
])
def test_reset_to_rejects_bad_states(envs, bad, match):
    with pytest.raises(ValueError, match=match):
        envs["umaze"].reset_to(bad)


def test_reset_to_accepts_a_ball_touching_a_wall(envs):
    # (1, 1) (centre (-1, 1)) is free; its lower wall is at Y = 0.5. A resting ball sits ~0.1 above.
    obs, _ = envs["umaze"].reset_to(np.array([-1.0, 0.605, 0.0, 0.0]))
    assert obs[1] == np.float32(0.605)


def test_step_rejects_nan_and_wrong_shape(envs):
    env = envs["umaze"]
    env.reset(seed=0)
    with pytest.raises(ValueError, match="not finite"):
        env.step(np.array([np.nan, 0.0]))
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(3))


@pytest.mark.parametrize("maze", MAZES)
def test_reset_is_d4rl_evaluation_reset(envs, maze):
    env = envs[maze]
    layout = LAYOUTS[maze]
    starts = np.array([env.reset(seed=s)[0] for s in range(3000)])
    centres = layout.cell_to_xy(layout.xy_to_cell(starts[:, :2]))
    assert np.all(np.abs(starts[:, :2] - centres) <= 0.1 + 1e-6)
    seen = {tuple(c) for c in layout.xy_to_cell(starts[:, :2])}
    assert seen == set(layout.free_cells)  # every empty cell and the goal cell
    assert layout.goal_cell in seen
    assert abs(starts[:, 2:].std() - 0.1) < 0.01 and abs(starts[:, 2:].mean()) < 0.01
    np.testing.assert_array_equal(env.reset(seed=7)[0], env.reset(seed=7)[0])


def test_at_rest_zeroes_the_velocities_and_keeps_the_positions():
    task = get_task("maze2d-large-hard")
    x, y = task.layout.cell_to_xy(task.layout.goal_cell)  # a free cell
    sims = np.array([[x, y, 4.5, -3.0], [x + 0.2, y, -1.0, 2.0]])
    obs = sims.astype(np.float32)
    rest_sims, rest_obs = task.at_rest(sims, obs)
    assert np.array_equal(rest_sims[:, :2], sims[:, :2]) and not rest_sims[:, 2:].any()
    assert np.array_equal(rest_obs[:, :2], obs[:, :2]) and not rest_obs[:, 2:].any()
    assert sims[0, 2] == 4.5  # the inputs are left as they were
    first, _ = task.make_env().reset_to(rest_sims[0])
    assert np.allclose(first, [x, y, 0.0, 0.0])
