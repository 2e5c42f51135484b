"""AntMazeEnv: D4RL's ant read off the built model, D4RL's maps, exact reset_to, reward, horizon,
flip detection and bad inputs."""

from __future__ import annotations

import warnings

import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from activerl.tasks.antmaze_env import (
    ANTMAZES,
    GOAL_RADIUS,
    NQ,
    SIM_DIM,
    AntMazeEnv,
    antmaze,
    flipped,
)

MAZES = ("umaze", "medium", "large")
R, G = "r", "g"
# D4RL locomotion/maze_env.py, the maps its antmaze-*-v2 envs evaluate on (U_MAZE_TEST,
# BIG_MAZE_TEST, HARDEST_MAZE_TEST): 1 wall, 0 free, r the start, g the evaluation goal.
D4RL_MAPS = {
    "umaze": [[1, 1, 1, 1, 1],
              [1, R, 0, 0, 1],
              [1, 1, 1, 0, 1],
              [1, G, 0, 0, 1],
              [1, 1, 1, 1, 1]],
    "medium": [[1, 1, 1, 1, 1, 1, 1, 1],
               [1, R, 0, 1, 1, 0, 0, 1],
               [1, 0, 0, 1, 0, 0, 0, 1],
               [1, 1, 0, 0, 0, 1, 1, 1],
               [1, 0, 0, 1, 0, 0, 0, 1],
               [1, 0, 1, 0, 0, 1, 0, 1],
               [1, 0, 0, 0, 1, 0, G, 1],
               [1, 1, 1, 1, 1, 1, 1, 1]],
    "large": [[1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1],
              [1, R, 0, 0, 0, 1, 0, 0, 0, 0, 0, 1],
              [1, 0, 1, 1, 0, 1, 0, 1, 0, 1, 0, 1],
              [1, 0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 1],
              [1, 0, 1, 1, 1, 1, 0, 1, 1, 1, 0, 1],
              [1, 0, 0, 1, 0, 1, 0, 0, 0, 0, 0, 1],
              [1, 1, 0, 1, 0, 1, 0, 1, 0, 1, 1, 1],
              [1, 0, 0, 1, 0, 0, 0, 1, 0, G, 0, 1],
              [1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1]],
}


@pytest.fixture(scope="module")
def envs():
    return {m: AntMazeEnv(m) for m in MAZES}


def _settled(env, steps=20):
    """The ant at rest on its legs at the start cell (D4RL's reset, then zero torque)."""
    env.reset(seed=0)
    for _ in range(steps):
        env.step(np.zeros(8))
    s = env.sim_state()
    s[NQ:] = 0.0
    return s


def test_the_model_is_d4rls_ant_at_10_hz_and_torque_30(envs):
    env = envs["umaze"]
    m = env.model
    assert (m.nq, m.nv, m.nu) == (15, 14, 8)
    assert m.opt.timestep == 0.02 and m.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    np.testing.assert_array_equal(m.actuator_gear[:, 0], np.ones(8))
    np.testing.assert_array_equal(m.actuator_ctrlrange, np.tile([-30.0, 30.0], (8, 1)))
    assert np.all(m.actuator_ctrllimited == 1)
    np.testing.assert_array_equal(m.geom_solimp[:, :3], np.tile([0.8, 0.8, 0.01], (m.ngeom, 1)))
    np.testing.assert_array_equal(m.qpos0[:3], [0.0, 0.0, 0.75])
    env.reset(seed=0)
    env.step(np.array([1.0, -1.0, 2.0, -3.0, 0.5, 0.0, 1.0, 1.0]))
    assert env.data.time == pytest.approx(0.1)  # one env step is 0.1 s: 10 Hz
    np.testing.assert_allclose(env.data.ctrl, [30, -30, 30, -30, 15, 0, 30, 30])  # clipped, x30


@pytest.mark.parametrize("maze", MAZES)
def test_layouts_start_and_goal_are_d4rls(maze):
    d4rl = D4RL_MAPS[maze]
    spec = antmaze(maze)
    np.testing.assert_array_equal(spec.layout.walls, [[c == 1 for c in row] for row in d4rl])
    cells = {c: (i, j) for i, row in enumerate(d4rl) for j, c in enumerate(row) if c in (R, G)}
    assert spec.start_cell == cells[R] and spec.goal_cell == cells[G]
    assert spec.horizon == (700 if maze == "umaze" else 1000)
    # D4RL's frame: the start cell at the origin, x along columns, y along rows, 4 per cell
    np.testing.assert_array_equal(spec.start_xy, [0.0, 0.0])
    i, j = cells[G]
    np.testing.assert_array_equal(spec.goal_xy, [4.0 * (j - 1), 4.0 * (i - 1)])


@pytest.mark.parametrize("maze", MAZES)
def test_frame_conversion_to_gymnasium_robotics(maze):
    from gymnasium_robotics.envs.maze.maze_v4 import Maze

    spec = ANTMAZES[maze]
    gr = Maze(spec.layout.maze_map(), 4, 0.5)
    for cell in spec.layout.free_cells:
        np.testing.assert_allclose(spec.to_gymnasium_robotics(spec.cell_to_xy(cell)),
                                   gr.cell_rowcol_to_xy(np.array(cell)))
    xy = np.random.default_rng(0).uniform(-4, 30, size=(50, 2))
    np.testing.assert_allclose(spec.from_gymnasium_robotics(spec.to_gymnasium_robotics(xy)), xy, atol=1e-12)
    for p in xy[:10]:
        np.testing.assert_array_equal(spec.xy_to_cell(p), gr.cell_xy_to_rowcol(spec.to_gymnasium_robotics(p)))


def test_reset_is_d4rls_noisy_start_and_repeats_with_its_seed(envs):
    env = envs["medium"]
    obs, info = env.reset(seed=3)
    assert obs.shape == (29,) and obs.dtype == np.float32
    np.testing.assert_array_equal(obs, env.sim_state().astype(np.float32))
    assert np.all(np.abs(obs[:2]) <= 0.1) and abs(obs[2] - 0.75) <= 0.1
    assert info == {"success": False, "flipped": False}
    np.testing.assert_array_equal(env.reset(seed=3)[0], obs)
    assert not np.array_equal(env.reset(seed=4)[0], obs)


@pytest.mark.parametrize("maze", MAZES)
def test_reset_to_is_exact_and_continues_the_trajectory(envs, maze):
    env = envs[maze]
    other = AntMazeEnv(maze)
    rng = np.random.default_rng(1)
    env.reset(seed=1)
    states, actions, next_obs = [], [], []
    for _ in range(60):
        states.append(env.sim_state())
        actions.append(rng.uniform(-1, 1, size=8).astype(np.float32))
        next_obs.append(env.step(actions[-1])[0])
    other.reset(seed=7)
    for _ in range(13):  # a different history before the resets
        other.step(rng.uniform(-1, 1, size=8))
    for k in rng.permutation(len(states)):
        obs, _ = other.reset_to(states[k])
        np.testing.assert_array_equal(obs, states[k].astype(np.float32))
        np.testing.assert_array_equal(other.sim_state(), states[k])
        np.testing.assert_array_equal(other.step(actions[k])[0], next_obs[k])


def test_success_within_the_goal_radius_is_reward_one_and_terminal(envs):
    env = envs["umaze"]
    rest = _settled(env)
    outcomes = set()
    for r in np.linspace(0.44, 0.56, 13):
        s = rest.copy()
        s[:2] = env.goal_xy + r * np.array([np.cos(1.0), np.sin(1.0)])
        env.reset_to(s)
        obs, reward, terminated, truncated, info = env.step(np.zeros(8))
        inside = bool(np.hypot(*(obs[:2].astype(np.float64) - env.goal_xy)) <= GOAL_RADIUS)
        assert reward == float(inside) and terminated == inside and info["success"] == inside
        assert truncated is False
        outcomes.add(inside)
    assert outcomes == {True, False}
    s = rest.copy()  # far from the goal: the start
    env.reset_to(s)
    assert env.step(np.zeros(8))[1:3] == (0.0, False)


def test_horizon_truncates_and_reset_to_restarts_it(envs):
    env = envs["umaze"]
    rest = _settled(env)
    env.reset_to(rest)
    flags = [env.step(np.zeros(8))[3] for _ in range(700)]
    assert not any(flags[:-1]) and flags[-1]
    short = AntMazeEnv("large", horizon=3)
    short.reset_to(rest)
    assert [short.step(np.zeros(8))[3] for _ in range(3)] == [False, False, True]
    short.reset_to(rest)
    assert short.step(np.zeros(8))[3] is False


def test_flip_detection_on_a_hand_set_quaternion(envs):
    env = envs["umaze"]
    s = _settled(env)
    assert env.reset_to(s)[1]["flipped"] is False
    s[2] = 0.5
    s[3:7] = [0.0, 1.0, 0.0, 0.0]  # half a turn about x: body z-axis points down
    assert env.reset_to(s)[1]["flipped"] is True
    _, _, terminated, truncated, info = env.step(np.zeros(8))
    assert info["flipped"] is True and not terminated and not truncated  # reported, not ended
    # the sign of 1 - 2(qx^2 + qy^2) on the unit quaternion, any scale
    half = np.radians([0, 80, 100, 180]) / 2
    q = np.stack([np.cos(half), np.sin(half), 0 * half, 0 * half], -1)
    for scale in (1.0, 1.3):
        np.testing.assert_array_equal(flipped(np.concatenate([np.zeros((4, 3)), scale * q], -1)),
                                      [False, False, True, True])


@pytest.mark.parametrize("bad, match", [
    (np.zeros(SIM_DIM - 1), r"shape \(29,\)"),
    (np.zeros((2, SIM_DIM)), r"shape \(29,\)"),
    ("nan_qvel", r"qvel\[3\] = nan"),
    ("zero_quaternion", "quaternion"),
    ("outer_wall", "inside a wall"),  # x = -2.4: inside column 0's wall
    ("into_wall", "inside a wall"),  # y = 1.9: the torso 0.1 from row 2's wall, 0.15 deep
])
def test_reset_to_rejects_bad_states(envs, bad, match):
    env = envs["umaze"]
    s = _settled(env)
    if isinstance(bad, str):
        if bad == "nan_qvel":
            s[NQ + 3] = np.nan
        elif bad == "zero_quaternion":
            s[3:7] = 0.0
        elif bad == "outer_wall":
            s[0] = -2.4
        else:
            s[1] = 1.9
        bad = s
    with pytest.raises(ValueError, match=match):
        env.reset_to(bad)


def test_reset_to_accepts_a_torso_touching_a_wall(envs):
    env = envs["umaze"]
    s = _settled(env)
    s[1] = 2.0 - 0.16  # row 2 (a wall) starts at y = 2: the torso (radius 0.25) 0.09 deep
    assert env.reset_to(s)[0][1] == np.float32(s[1])


def test_bad_maze_horizon_and_action():
    with pytest.raises(ValueError, match="unknown antmaze 'hard'; known: umaze, medium, large"):
        AntMazeEnv("hard")
    with pytest.raises(ValueError, match="horizon"):
        AntMazeEnv("umaze", horizon=0)
    env = AntMazeEnv("umaze")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(8,\)"):
        env.step(np.zeros(7))
    with pytest.raises(ValueError, match="not finite"):
        env.step(np.full(8, np.nan))


def test_gymnasium_check_env(envs):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", message=".*infinity.*")  # the state is unbounded
        check_env(AntMazeEnv("umaze"), skip_render_check=True)
