"""AntWalkerEnv: AntMaze's ant on an open floor, the direction reward's sign and scale, seeded
direction draws, unhealthy termination, the horizon; and the waypoint controller's input."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from activerl.tasks.ant_controller import SHIPPED_NAME, AntWaypointController
from activerl.tasks.ant_walker_env import DT, OBS_DIM, AntWalkerEnv, healthy, observation
from activerl.tasks.antmaze_env import NQ, AntMazeEnv
from activerl.tasks.behavior_policy import shipped_policy_path
from tests.tasks.ant_helpers import tiny_walker_policy


@pytest.fixture(scope="module")
def env():
    return AntWalkerEnv()


def _standing(env, vx=0.0, vy=0.0):
    """The noiseless standing pose with the torso moving at (vx, vy)."""
    s = np.concatenate([env.model.qpos0, np.zeros(env.model.nv)])
    s[NQ:NQ + 2] = vx, vy
    return s


def test_same_ant_as_the_maze_without_walls(env):
    maze = AntMazeEnv("umaze").model
    m = env.model
    assert (m.nq, m.nv, m.nu) == (maze.nq, maze.nv, maze.nu)
    assert m.opt.timestep == maze.opt.timestep and m.opt.disableflags == maze.opt.disableflags
    np.testing.assert_array_equal(m.body_mass, maze.body_mass)
    np.testing.assert_array_equal(m.actuator_ctrlrange, maze.actuator_ctrlrange)
    assert maze.ngeom - m.ngeom == int(AntMazeEnv("umaze").maze_spec.layout.walls.sum())


def test_observation_is_the_body_state_then_the_unit_direction(env):
    obs, info = env.reset(seed=0)
    assert obs.shape == (OBS_DIM,) == (29,) and obs.dtype == np.float32
    np.testing.assert_array_equal(obs[:27], env.sim_state()[2:].astype(np.float32))
    np.testing.assert_allclose(obs[27:], info["direction"], atol=1e-7)
    assert np.linalg.norm(info["direction"]) == pytest.approx(1.0)
    assert np.abs(info["xy"]).max() <= 0.1 and info["healthy"] and not info["flipped"]
    again, _ = AntWalkerEnv().reset(seed=0)
    np.testing.assert_array_equal(obs, again)
    assert not np.array_equal(obs, AntWalkerEnv().reset(seed=1)[0])


def test_reward_is_speed_along_the_direction(env):
    rewards = {}
    for sign in (1.0, -1.0):
        env.reset_to(_standing(env, vx=1.0), direction=[sign, 0.0])
        _, rewards[sign], terminated, _, info = env.step(np.zeros(8))
        assert not terminated
    xy = info["xy"]  # both runs start and move alike: the direction does not enter the dynamics
    assert rewards[1.0] > 0.1 and rewards[-1.0] == -rewards[1.0]
    assert rewards[1.0] == pytest.approx(xy[0] / DT, rel=1e-9, abs=1e-9)
    env.reset_to(_standing(env, vx=1.0), direction=[0.0, 3.0])  # made unit; sideways: ~0
    _, r, _, _, info = env.step(np.zeros(8))
    assert r == pytest.approx(info["xy"][1] / DT) and abs(r) < 0.1 * rewards[1.0]


def test_direction_is_redrawn_every_100_steps_from_the_seed():
    def directions(seed):
        e = AntWalkerEnv()
        obs, _ = e.reset(seed=seed)
        scored, observed = [], [obs[27:]]
        for _ in range(250):
            obs, _, terminated, _, info = e.step(np.zeros(8))
            assert not terminated
            scored.append(info["direction"])
            observed.append(obs[27:])
        return np.array(scored), np.array(observed)

    scored, observed = directions(3)
    blocks = [scored[0:100], scored[100:200], scored[200:250]]
    for block in blocks:
        np.testing.assert_array_equal(block, np.broadcast_to(block[0], block.shape))
    assert not np.allclose(blocks[0][0], blocks[1][0]) and not np.allclose(blocks[1][0], blocks[2][0])
    # Step 100 is scored on the old direction; its observation carries the new one.
    np.testing.assert_allclose(observed[100], blocks[1][0], atol=1e-7)
    np.testing.assert_allclose(observed[99], blocks[0][0], atol=1e-7)
    np.testing.assert_array_equal(directions(3)[0], scored)
    assert not np.allclose(directions(4)[0], scored)


@pytest.mark.parametrize("case", ["flipped", "too_high"])
def test_an_unhealthy_ant_terminates(env, case):
    s = _standing(env)
    if case == "flipped":  # on its back, torso z 0.75: inside the healthy z range
        s[3:7] = [0.0, 1.0, 0.0, 0.0]
    else:  # in the air: still above 1.0 after the step's fall
        s[2] = 1.6
    env.reset_to(s, direction=[1.0, 0.0])
    _, _, terminated, truncated, info = env.step(np.zeros(8))
    assert terminated and not truncated and not info["healthy"]
    assert info["flipped"] == (case == "flipped")
    env.reset_to(_standing(env), direction=[1.0, 0.0])
    assert not env.step(np.zeros(8))[2]


def test_healthy_z_range_is_closed_at_0_2_and_1_0(env):
    s = _standing(env)
    for z, ok in [(0.2, True), (1.0, True), (0.19, False), (1.01, False)]:
        s[2] = z
        assert healthy(s) == ok, z
    s[NQ] = np.nan
    assert not healthy(s)


def test_horizon_truncates():
    e = AntWalkerEnv(horizon=3)
    e.reset(seed=0)
    ends = [e.step(np.zeros(8))[2:4] for _ in range(3)]
    assert ends == [(False, False), (False, False), (False, True)]


def test_bad_input_is_refused(env):
    with pytest.raises(ValueError, match="sim_state"):
        env.reset_to(np.zeros(28))
    with pytest.raises(ValueError, match="direction"):
        env.reset_to(_standing(env), direction=[0.0, 0.0])
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action must have shape"):
        env.step(np.zeros(7))
    with pytest.raises(ValueError, match="not finite"):
        env.step(np.full(8, np.nan))
    with pytest.raises(ValueError, match="resample_every"):
        AntWalkerEnv(resample_every=0)


# --- The controller: AntMaze observation + waypoint -> the walker's input ---


def test_controller_feeds_the_walker_the_unit_vector_to_the_waypoint():
    maze = AntMazeEnv("medium")
    obs = np.stack([maze.reset(seed=i)[0] for i in range(3)])
    waypoints = obs[:, :2] + np.array([[3.0, 4.0], [0.0, -2.0], [-1.0, 0.0]])
    x = AntWaypointController.policy_input(obs, waypoints)
    assert x.shape == (3, 29) and x.dtype == np.float32
    np.testing.assert_array_equal(x[:, :27], obs[:, 2:])
    np.testing.assert_allclose(x[:, 27:], [[0.6, 0.8], [0.0, -1.0], [-1.0, 0.0]], atol=1e-6)
    # The same input as the training env's, for the same body state and direction.
    np.testing.assert_array_equal(x, observation(obs, x[:, 27:]))
    walker = AntWalkerEnv()
    wobs, _ = walker.reset_to(np.asarray(obs[0], np.float64), direction=[3.0, 4.0])
    np.testing.assert_allclose(x[0], wobs, atol=1e-6)

    controller = AntWaypointController(tiny_walker_policy())
    actions = controller.act(obs, waypoints)
    assert actions.shape == (3, 8) and np.all(np.abs(actions) <= 1.0)
    np.testing.assert_allclose(actions, controller.policy.act(x), atol=1e-6)
    # One waypoint for every row broadcasts.
    assert controller.act(obs, [8.0, 8.0]).shape == (3, 8)


def test_controller_refuses_what_it_cannot_follow():
    maze = AntMazeEnv("umaze")
    obs = maze.reset(seed=0)[0][None]
    with pytest.raises(ValueError, match="at its torso"):
        AntWaypointController.policy_input(obs, obs[:, :2])
    with pytest.raises(ValueError, match=r"shape \[B, 29\]"):
        AntWaypointController.policy_input(obs[0], [1.0, 1.0])
    with pytest.raises(ValueError, match="the walking ant maps 29 -> 8"):
        AntWaypointController(tiny_walker_policy(obs_dim=27))


@pytest.mark.skipif(not shipped_policy_path(SHIPPED_NAME).is_file(),
                    reason="the walking ant is not trained yet (activerl behavior train ant-walker)")
def test_shipped_walker_walks_where_it_is_told():
    controller = AntWaypointController.shipped()
    meta = controller.policy.info
    for key in ("command", "training_config", "sac_updates", "evaluation"):
        assert key in meta, key
    env = AntWalkerEnv()
    obs, _ = env.reset(seed=0)
    speeds = []
    for _ in range(300):  # three commanded directions
        obs, r, terminated, _, _ = env.step(controller.policy.act(obs[None])[0])
        assert not terminated
        speeds.append(r)
    assert np.mean(speeds) > 0.2, np.mean(speeds)  # random actions: ~0


def test_gymnasium_check_env():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", message=".*infinity.*")  # the state is unbounded
        check_env(AntWalkerEnv(), skip_render_check=True)
