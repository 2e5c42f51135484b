"""The roundabout env (observation, starts, exits, termination, seeding) and its route expert."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import activerl  # noqa: F401  (registers the envs)
from activerl.tasks.registry import ROUNDABOUT_ENV_ID
from activerl.tasks.roundabout_env import (
    EGO_FEATURES,
    NEIGHBOUR_FEATURES,
    OBS_DIM,
    RING_RADII,
    RoundaboutDrivingEnv,
    ring_waypoint,
)
from activerl.tasks.roundabout_expert import RouteExpert

EXIT_REWARDS = {"east": 1.0, "north": 0.0, "west": 5.0}


@pytest.fixture(scope="module")
def quiet_env():
    return RoundaboutDrivingEnv(traffic=False)


@pytest.fixture(scope="module")
def traffic_env():
    return RoundaboutDrivingEnv(traffic=True)


def drive(env, exit, seed=0, start=None):
    """One expert episode: (steps, return, last reward, terminated, truncated, last info)."""
    env.reset(seed=seed, options=None if start is None else {"ego_start": start})
    expert = RouteExpert(env, exit)
    expert.reset()
    total, steps = 0.0, 0
    while True:
        _, reward, terminated, truncated, info = env.step(expert.act())
        total, steps = total + reward, steps + 1
        if terminated or truncated:
            return steps, total, reward, terminated, truncated, info


def test_observation_is_the_ego_absolute_and_the_nearest_cars_relative(traffic_env):
    obs, _ = traffic_env.reset(seed=0)
    assert obs.shape == (OBS_DIM,) == traffic_env.observation_space.shape and obs.dtype == np.float32
    ego = traffic_env.vehicle
    np.testing.assert_allclose(obs[:2], ego.position, atol=1e-4)
    np.testing.assert_allclose(obs[2:4], ego.velocity, atol=1e-4)
    np.testing.assert_allclose(obs[4:7], [math.cos(ego.heading), math.sin(ego.heading), ego.speed], atol=1e-6)
    others = sorted((v for v in traffic_env.road.vehicles if v is not ego),
                    key=lambda v: np.linalg.norm(v.position - ego.position))
    assert len(others) >= 4  # highway-env spawns 4 IDM cars
    slots = obs[EGO_FEATURES:].reshape(-1, NEIGHBOUR_FEATURES)
    for slot, car in zip(slots, others, strict=False):
        assert slot[0] == 1.0
        np.testing.assert_allclose(slot[1:3], car.position - ego.position, atol=1e-4)
        np.testing.assert_allclose(slot[3:5], car.velocity - ego.velocity, atol=1e-4)
    np.testing.assert_array_equal(slots[len(others):], 0.0)  # absent cars: zero, flag 0


def test_without_traffic_only_the_ego_is_on_the_road(quiet_env):
    obs, _ = quiet_env.reset(seed=0)
    assert quiet_env.road.vehicles == [quiet_env.vehicle]
    np.testing.assert_array_equal(obs[EGO_FEATURES:], 0.0)
    np.testing.assert_allclose(obs[:2], [2.0, 45.0])  # highway-env's south-entry start


@pytest.mark.parametrize("k", range(8))
def test_ring_waypoints_put_the_ego_on_the_ring_facing_along_it(quiet_env, k):
    quiet_env.reset(options={"ego_start": dict(ring_waypoint(k), speed=8.0)})
    ego = quiet_env.vehicle
    angle = math.radians(90.0 - 45.0 * k)  # k = 0 south (y points down), 2 east, 4 north, 6 west
    np.testing.assert_allclose(ego.position, RING_RADII[1] * np.array([math.cos(angle), math.sin(angle)]),
                               atol=1e-6)
    # Counter-clockwise on screen: the polar angle decreases along the ring.
    np.testing.assert_allclose([math.cos(ego.heading), math.sin(ego.heading)],
                               [math.sin(angle), -math.cos(angle)], atol=1e-9)
    assert ego.speed == 8.0 and ego.lane_index == ring_waypoint(k)["lane"]


@pytest.mark.parametrize("exit", ["east", "north", "west"])
def test_expert_takes_the_chosen_exit_without_traffic(quiet_env, exit):
    steps, total, last, terminated, truncated, info = drive(quiet_env, exit)
    assert terminated and not truncated and steps < quiet_env.horizon
    assert info["exit"] == exit and not info["crashed"] and not info["off_road"]
    assert total == last == EXIT_REWARDS[exit]


def test_expert_reaches_the_west_exit_from_a_ring_point(quiet_env):
    _, total, _, terminated, _, info = drive(quiet_env, "west", start=dict(ring_waypoint(3), speed=8.0))
    assert terminated and info["exit"] == "west" and total == 5.0


def test_expert_takes_the_chosen_exit_in_traffic_without_crashing(traffic_env):
    exits = list(EXIT_REWARDS)
    outcomes = [drive(traffic_env, exits[seed % 3], seed=seed) for seed in range(9)]
    for seed, (_, total, _, terminated, _, info) in enumerate(outcomes):
        exit = exits[seed % 3]
        assert terminated and info["exit"] == exit and not info["crashed"], (seed, info)
        assert total == EXIT_REWARDS[exit]


def test_leaving_the_road_terminates_without_reward(quiet_env):
    quiet_env.reset(seed=0)
    for _ in range(quiet_env.horizon):
        _, reward, terminated, truncated, info = quiet_env.step(np.array([1.0, 1.0]))
        if terminated or truncated:
            break
    assert terminated and not truncated and info["off_road"] and info["exit"] is None and reward == 0.0


def test_standing_still_truncates_at_25_seconds(quiet_env):
    quiet_env.reset(seed=0, options={"ego_start": {"speed": 0.0}})
    flags = [quiet_env.step(np.array([-1.0, 0.0]))[2:4] for _ in range(quiet_env.horizon)]
    assert quiet_env.horizon == 125 and flags == [(False, False)] * 124 + [(False, True)]


def test_same_seed_same_trajectory(traffic_env):
    actions = np.random.default_rng(0).uniform(-0.3, 0.3, (15, 2))

    def rollout(seed):
        obs = [traffic_env.reset(seed=seed)[0]]
        obs += [traffic_env.step(a)[0] for a in actions]
        return np.array(obs)

    first = rollout(3)
    np.testing.assert_array_equal(first, rollout(3))
    assert not np.array_equal(first[0], rollout(4)[0])


def test_registered_env_builds():
    env = gym.make(ROUNDABOUT_ENV_ID, traffic=False)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (OBS_DIM,) and env.action_space.shape == (2,)


def test_bad_input_names_the_value():
    env = RoundaboutDrivingEnv(traffic=False)
    with pytest.raises(ValueError, match="unknown exit 'up'"):
        RouteExpert(env, "up")
    with pytest.raises(ValueError, match="k must be an integer in"):
        ring_waypoint(8)
    with pytest.raises(ValueError, match="not a lane of the roundabout"):
        env.reset(options={"ego_start": {"lane": ("se", "nx", 0)}})
    with pytest.raises(ValueError, match="longitudinal 99.0 is outside"):
        env.reset(options={"ego_start": dict(ring_waypoint(0), longitudinal=99.0)})
    with pytest.raises(ValueError, match="unknown ego_start keys"):
        env.reset(options={"ego_start": {"x": 0.0}})
    with pytest.raises(ValueError, match="unknown reset options"):
        env.reset(options={"config": {"duration": 5}})
    with pytest.raises(ValueError, match="unknown highway-env config keys"):
        RoundaboutDrivingEnv(config={"vehicles_count": 10})
    with pytest.raises(ValueError, match="set by the env's own arguments"):
        RoundaboutDrivingEnv(config={"duration": 5})


def test_a_start_off_the_ring_or_a_setting_highway_env_would_ignore_stops():
    env = RoundaboutDrivingEnv(traffic=False)
    with pytest.raises(ValueError, match="k must be an integer in"):
        ring_waypoint(-1)
    with pytest.raises(ValueError, match="the ring has lanes 0 and 1, got lane 2"):
        ring_waypoint(0, lane=2)
    with pytest.raises(ValueError, match=r"lateral 3.0 is off lane \('sx', 'se', 1\)"):
        env.reset(options={"ego_start": dict(ring_waypoint(0), lateral=3.0)})
    with pytest.raises(ValueError, match="speed 30.0 is outside"):
        env.reset(options={"ego_start": dict(ring_waypoint(0), speed=30.0)})
    # Keys RoundaboutEnv knows, but its reward, which this env replaces, is all that reads them.
    for key in ("collision_reward", "high_speed_reward", "normalize_reward"):
        with pytest.raises(ValueError, match=rf"\['{key}'\] set highway-env's roundabout reward"):
            RoundaboutDrivingEnv(config={key: 1})
    with pytest.raises(ValueError, match="other_vehicles_type 'highway_env.vehicle.behavior.LinearVehicle'"):
        RoundaboutDrivingEnv(config={"other_vehicles_type": "highway_env.vehicle.behavior.LinearVehicle"})
    RoundaboutDrivingEnv(traffic=False, config={"incoming_vehicle_destination": 1})  # one it does read
