"""reset_to is exact: any stored dataset state replays its transition bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from activerl.tasks.locomotion_env import ENVS, LocomotionEnv


@pytest.mark.parametrize("env", list(ENVS))
def test_reset_to_replays_dataset_transitions(env, random_task):
    task = random_task(env)
    t = task.full_dataset(progress=False)
    sim_env = task.make_env()
    rows = np.random.default_rng(0).choice(len(t), 60, replace=False)
    for i in rows:
        obs, _ = sim_env.reset_to(t.sim_states[i])
        np.testing.assert_array_equal(obs, t.observations[i])
        np.testing.assert_array_equal(sim_env.sim_state(), t.sim_states[i])
        next_obs, reward, terminated, truncated, _ = sim_env.step(t.actions[i])
        np.testing.assert_array_equal(next_obs, t.next_observations[i])
        assert np.float32(reward) == t.rewards[i]
        assert terminated == t.terminals[i] and not truncated


@pytest.mark.parametrize("env", list(ENVS))
def test_reset_to_restarts_the_time_limit_and_checks_states(env):
    e = LocomotionEnv(env, horizon=4)
    e.reset(seed=0)
    state = e.sim_state()
    for _ in range(3):
        e.step(np.zeros(e.spec_.act_dim))
    e.reset_to(state)
    flags = [e.step(np.zeros(e.spec_.act_dim))[3] for _ in range(4)]
    assert flags == [False, False, False, True]
    with pytest.raises(ValueError, match=r"sim_state.*shape"):
        e.reset_to(state[:-1])
    bad = state.copy()
    bad[2] = np.nan
    with pytest.raises(ValueError, match="finite"):
        e.reset_to(bad)
    with pytest.raises(ValueError, match="action"):
        e.step(np.full(e.spec_.act_dim, np.inf))


def test_state_from_observation_where_exact():
    # HalfCheetah observes all of qpos[1:] and qvel unclipped: the observation gives the state back.
    e = LocomotionEnv("halfcheetah")
    e.reset(seed=1)
    for _ in range(20):
        obs, *_ = e.step(np.full(6, 0.5))
    true_state = e.sim_state()
    state = e.state_from_observation(obs, x=123.0)
    assert state[0] == 123.0
    np.testing.assert_array_equal(e.reset_to(state)[0], obs)
    after_true = (e.reset_to(true_state), e.step(np.full(6, 0.5)))[1]
    after_obs = (e.reset_to(state), e.step(np.full(6, 0.5)))[1]
    np.testing.assert_allclose(after_obs[0], after_true[0], atol=1e-4)  # float32-rounded state
    assert abs(after_obs[1] - after_true[1]) < 1e-3  # x does not change the reward

    # Hopper clips observed velocities: a velocity at the bound does not determine the state.
    h = LocomotionEnv("hopper")
    obs, _ = h.reset(seed=0)
    obs = obs.copy()
    obs[7] = 10.0
    with pytest.raises(ValueError, match="clip bound"):
        h.state_from_observation(obs)
    obs[7] = 9.5
    assert h.state_from_observation(obs).shape == (12,)
