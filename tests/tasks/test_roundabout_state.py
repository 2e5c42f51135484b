"""The roundabout's `sim_state` / `reset_to`: a stored scene, traffic included, drives on exactly."""

from __future__ import annotations

import numpy as np
import pytest

from activerl.tasks import roundabout_state as rs
from activerl.tasks.roundabout_env import RoundaboutDrivingEnv, ring_waypoint
from activerl.tasks.roundabout_expert import RouteExpert


@pytest.fixture(scope="module")
def env():
    return RoundaboutDrivingEnv(traffic=True, start_noise=True)


def record(env, seed, exit, start=None, noise=0.1):
    """One noisy expert episode: (states before each step, actions, observations [T + 1], last flags)."""
    obs, _ = env.reset(seed=seed, options=None if start is None else {"ego_start": start})
    expert = RouteExpert(env, exit)
    expert.reset()
    rng = np.random.default_rng(seed)
    states, actions, observations = [], [], [obs]
    while True:
        states.append(env.sim_state())
        action = np.clip(expert.act() + rng.normal(0.0, noise, 2), -1.0, 1.0).astype(np.float32)
        actions.append(action)
        obs, _, terminated, truncated, _ = env.step(action)
        observations.append(obs)
        if terminated or truncated:
            return states, actions, observations, (terminated, truncated)


@pytest.mark.parametrize(("seed", "exit", "start"), [
    (0, "west", None),  # the south entry through the whole ring, 4 cars about
    (1, "north", dict(ring_waypoint(7), speed=0.0)),  # from a standstill on the ring, 2 or more cars about
])
def test_reset_to_a_stored_state_replays_the_trajectory_bit_for_bit(env, seed, exit, start):
    states, actions, observations, flags = record(env, seed, exit, start)
    assert len(actions) >= 40 and min(s[2] for s in states) >= 3  # tens of steps, in traffic
    other = RoundaboutDrivingEnv(traffic=True)  # another env: nothing carries over but the state
    for begin in (0, len(actions) // 3, 2 * len(actions) // 3):
        obs, _ = other.reset_to(states[begin], restart_clock=False)
        np.testing.assert_array_equal(obs, observations[begin])
        for t in range(begin, len(actions)):
            np.testing.assert_array_equal(other.sim_state(), states[t], err_msg=f"state {t} from {begin}")
            obs, _, terminated, truncated, _ = other.step(actions[t])
            np.testing.assert_array_equal(obs, observations[t + 1], err_msg=f"step {t} from {begin}")
        assert (terminated, truncated) == flags


def test_reset_to_restarts_the_clock_unless_asked_to_keep_it(env):
    env.reset(seed=2)
    for _ in range(10):
        env.step(np.array([0.2, 0.0]))
    state = env.sim_state()
    assert state[0] == 30 and state[1] == pytest.approx(2.0)  # 10 policy steps of 3 frames, 0.2 s each
    other = RoundaboutDrivingEnv(traffic=True)
    other.reset_to(state)
    assert other.steps == 0 and other.time == 0
    other.reset_to(state, restart_clock=False)
    assert other.steps == 30 and other.time == env.time


def test_the_layout_holds_every_car_with_its_route(env):
    env.reset(seed=0)
    state = env.sim_state()
    assert state.shape == (rs.STATE_DIM,) and state[2] == len(env.road.vehicles) == 5
    rows = state[rs.HEADER_DIM:].reshape(rs.MAX_VEHICLES, rs.VEHICLE_DIM)
    for row, car in zip(rows, env.road.vehicles, strict=True):
        np.testing.assert_array_equal(row[:2], car.position)
        assert row[rs.F["heading"]] == car.heading and row[rs.F["speed"]] == car.speed
    restored = RoundaboutDrivingEnv(traffic=True)
    restored.reset_to(state)
    for mine, theirs in zip(restored.road.vehicles[1:], env.road.vehicles[1:], strict=True):
        assert mine.route == theirs.route and mine.route is not theirs.route  # next_lane pops its own
        assert (mine.target_lane_index, mine.timer, mine.DELTA) == (theirs.target_lane_index, theirs.timer,
                                                                    theirs.DELTA)


def test_bad_states_name_what_is_wrong(env):
    env.reset(seed=0)
    good = env.sim_state()
    with pytest.raises(ValueError, match=rf"shape \({rs.STATE_DIM},\)"):
        env.reset_to(good[:-1])
    with pytest.raises(ValueError, match=r"columns \[4\] are not"):
        env.reset_to(np.where(np.arange(rs.STATE_DIM) == 4, np.nan, good))
    with pytest.raises(ValueError, match="vehicle count 6.0 must be an integer in"):
        env.reset_to(np.where(np.arange(rs.STATE_DIM) == 2, 6.0, good))
    with pytest.raises(ValueError, match="steps 375.0 must be an integer in"):
        env.reset_to(np.where(np.arange(rs.STATE_DIM) == 0, 375.0, good))
    lane_to = rs.HEADER_DIM + rs.F["lane_to"]
    with pytest.raises(ValueError, match=r"vehicle 0's lane \('ser', 'ee', 0\) is not a lane"):
        env.reset_to(np.where(np.arange(rs.STATE_DIM) == lane_to, rs.NODE_CODE["ee"], good))
    with pytest.raises(ValueError, match="name no lane"):
        env.reset_to(np.where(np.arange(rs.STATE_DIM) == lane_to, 99.0, good))
    np.testing.assert_array_equal(env.sim_state(), good)  # a refused state leaves the scene as it was
    car = env.road.vehicles[1]
    car.route = car.route[:1] + car.route[2:]
    with pytest.raises(ValueError, match="vehicle 1's route .* is not a plan_route_to plan"):
        env.sim_state()
