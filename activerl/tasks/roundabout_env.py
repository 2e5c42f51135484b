"""highway-env's roundabout as the paper's CARLA roundabout: continuous driving to one of four exits.

Geometry (highway-env's, screen coordinates: x east, **y south**, centre (0, 0)): a two-lane ring,
lane 0 at radius 20 m and lane 1 at 24 m, driven counter-clockwise on screen; the ego enters from
the south on `ser -> ses -> se` and meets the exits east, north, west, south in that order.

- Action: [acceleration, steering] in [-1, 1]^2 -> +-5 m/s^2, +-pi/4 rad; speed kept in [0, 20] m/s.
- Observation (`OBS_DIM` floats): the ego's absolute [x, y, vx, vy, cos h, sin h, speed], then the
  `NEIGHBOURS` nearest other vehicles by distance, nearest first, each [present, dx, dy, dvx, dvy,
  cos h, sin h] with position and velocity *relative to the ego* in world axes; absent slots are 0.
- Reward: on the step that takes an exit, +1 east, +5 west, 0 north or south; 0 otherwise.
- Termination: an exit taken, a crash, or the ego off every lane; truncation at `duration` (25 s).
- Policy at 5 Hz over a 15 Hz simulation, so `horizon` = 125 steps.
- Traffic: highway-env's IDM cars as its `RoundaboutEnv` spawns them; cars that crash into each
  other are removed (their wrecks at the entries otherwise block the ego).

Start states: `reset(options={"ego_start": {...}})` puts the ego on any lane position for that
episode: `lane` (a lane index such as ("ee", "nx", 1)), `longitudinal`, `lateral`, `heading_offset`
(rad, added to the lane's heading) and `speed`; `ring_waypoint(k)` gives the paper's 8 ring points.
Without it the ego starts as highway-env's: south entry, s = 125 m on `ser`, 8 m/s; with
`start_noise=True` that start is drawn from `START_NOISE` (the offline data's starts) with the
env's seeded generator, after the other cars. Other cars spawned within `START_CLEARANCE` of the
ego are removed (highway-env places them without looking where a custom start put the ego).

`sim_state()` / `reset_to(state)` store and restore the whole scene (`activerl.tasks.roundabout_state`).
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
from highway_env.envs.common.observation import ObservationType
from highway_env.envs.roundabout_env import RoundaboutEnv

from activerl.tasks.base import ResettableEnv
from activerl.tasks.roundabout_state import NPC_CLASS, SceneCodec, check_state

NEIGHBOURS = 5
EGO_FEATURES = 7  # x, y, vx, vy, cos h, sin h, speed
NEIGHBOUR_FEATURES = 7  # present, dx, dy, dvx, dvy, cos h, sin h
OBS_DIM = EGO_FEATURES + NEIGHBOURS * NEIGHBOUR_FEATURES

SPEED_RANGE = (0.0, 20.0)  # [m/s]; without it ContinuousAction lets the car reverse
RING_RADII = (20.0, 24.0)  # lanes 0 and 1 [m]
EXIT_RADIUS = 35.0  # [m]: beyond it, on an exit arm's lanes, the exit counts as taken

# Each exit: its lanes (from, to) and the episode's reward for taking it.
EXITS: dict[str, tuple[frozenset[tuple[str, str]], float]] = {
    "east": (frozenset({("ex", "exs"), ("exs", "exr")}), 1.0),
    "north": (frozenset({("nx", "nxs"), ("nxs", "nxr")}), 0.0),
    "west": (frozenset({("wx", "wxs"), ("wxs", "wxr")}), 5.0),
    "south": (frozenset({("sx", "sxs"), ("sxs", "sxr")}), 0.0),
}
# The end node of each exit arm (a route's goal).
EXIT_NODES = {"east": "exr", "north": "nxr", "west": "wxr", "south": "sxr"}

# The ring's nodes with their polar angle [deg, screen coordinates]; a ring lane runs from a node
# to the next with decreasing angle (counter-clockwise on screen).
RING_NODES = (("se", 66.0), ("ex", 24.0), ("ee", -24.0), ("nx", -66.0),
              ("ne", -114.0), ("wx", -156.0), ("we", 156.0), ("sx", 114.0))
RING_POINTS = 8  # the paper's candidate starts, equidistant on the ring

DEFAULT_START = {"lane": ("ser", "ses", 0), "longitudinal": 125.0, "lateral": 0.0,
                 "heading_offset": 0.0, "speed": 8.0}
START_KEYS = frozenset(DEFAULT_START)
# The offline data's (and `start_noise=True`'s) south-entry starts: uniform ranges around the default.
START_NOISE = {"longitudinal": (95.0, 125.0), "lateral": (-0.5, 0.5), "heading_offset": (-0.05, 0.05),
               "speed": (6.0, 10.0)}
START_CLEARANCE = 20.0  # [m]: other cars spawned nearer the ego than this are removed
# RoundaboutEnv's reward settings: this env's own reward (the exits) never reads them.
IGNORED_CONFIG = frozenset({"collision_reward", "high_speed_reward", "right_lane_reward",
                            "lane_change_reward", "normalize_reward"})


def ring_waypoint(k: int, lane: int = 1) -> dict:
    """The k-th of the 8 ring points (k = 0 south, 2 east, 4 north, 6 west; polar angle 90 - 45k
    degrees) on ring lane `lane`, as an `ego_start` without speed: lane index, longitudinal,
    lateral 0, heading offset 0 (the ego faces along the ring)."""
    if not isinstance(k, int | np.integer) or not 0 <= k < RING_POINTS:
        raise ValueError(f"ring_waypoint: k must be an integer in [0, {RING_POINTS}), got {k!r}")
    if lane not in (0, 1):
        raise ValueError(f"ring_waypoint: the ring has lanes 0 and 1, got lane {lane!r}")
    angle = 90.0 - 45.0 * k
    for i, (start, start_angle) in enumerate(RING_NODES):
        end, end_angle = RING_NODES[(i + 1) % len(RING_NODES)]
        span = (start_angle - end_angle) % 360.0
        into = (start_angle - angle) % 360.0
        if into < span:
            return {"lane": (start, end, lane), "longitudinal": RING_RADII[lane] * math.radians(into),
                    "lateral": 0.0, "heading_offset": 0.0}
    raise AssertionError(f"ring_waypoint: angle {angle} lies on no ring lane")  # the nodes close the ring


class NearestVehiclesObservation(ObservationType):
    """The ego's absolute kinematics and its nearest vehicles' relative ones, in plain numpy.

    Replaces highway-env's pandas Kinematics observation, which costs about 60% of a step."""

    def __init__(self, env: RoundaboutDrivingEnv, neighbours: int = NEIGHBOURS):
        super().__init__(env)
        self.neighbours = neighbours

    def space(self) -> gym.spaces.Box:
        dim = EGO_FEATURES + self.neighbours * NEIGHBOUR_FEATURES
        return gym.spaces.Box(-np.inf, np.inf, shape=(dim,), dtype=np.float32)

    def observe(self) -> np.ndarray:
        ego = self.observer_vehicle
        obs = np.zeros(EGO_FEATURES + self.neighbours * NEIGHBOUR_FEATURES, np.float32)
        velocity = ego.velocity
        obs[:EGO_FEATURES] = (*ego.position, *velocity, math.cos(ego.heading), math.sin(ego.heading),
                              ego.speed)
        others = [v for v in self.env.road.vehicles if v is not ego]
        if not others:
            return obs
        positions = np.array([v.position for v in others])
        order = np.argsort(np.linalg.norm(positions - ego.position, axis=1), kind="stable")
        for slot, i in enumerate(order[: self.neighbours]):
            v = others[i]
            base = EGO_FEATURES + slot * NEIGHBOUR_FEATURES
            obs[base:base + NEIGHBOUR_FEATURES] = (1.0, *(v.position - ego.position),
                                                  *(v.velocity - velocity),
                                                  math.cos(v.heading), math.sin(v.heading))
        return obs


class RoundaboutDrivingEnv(RoundaboutEnv, ResettableEnv):
    """The roundabout task's MDP (see the module docstring).

    traffic: spawn highway-env's IDM cars. start_noise: draw the default south-entry start from
    `START_NOISE`. config: further highway-env settings (keys of `RoundaboutEnv.default_config()`;
    a key this env would ignore, unknown or one of its rewards', raises instead).
    minari_dataset_id: kept as `self.minari_dataset_id`, no effect on the MDP.
    """

    def __init__(self, traffic: bool = True, duration: float = 25.0, policy_frequency: int = 5,
                 simulation_frequency: int = 15, neighbours: int = NEIGHBOURS, start_noise: bool = False,
                 config: dict | None = None, minari_dataset_id: str | None = None,
                 render_mode: str | None = None):
        if simulation_frequency % policy_frequency:
            raise ValueError(f"roundabout: simulation_frequency {simulation_frequency} must be a multiple "
                             f"of policy_frequency {policy_frequency}")
        if not duration > 0:
            raise ValueError(f"roundabout: duration must be positive, got {duration}")
        self.traffic = bool(traffic)
        self.start_noise = bool(start_noise)
        self._kwargs = {"traffic": self.traffic, "duration": duration, "policy_frequency": policy_frequency,
                        "simulation_frequency": simulation_frequency, "neighbours": neighbours,
                        "start_noise": self.start_noise, "config": dict(config or {})}
        self.neighbours = int(neighbours)
        self.minari_dataset_id = minari_dataset_id
        self.horizon = int(round(duration * policy_frequency))
        self._start: dict | None = None  # this episode's ego_start; None: the default (noisy) one
        self.exit_taken: str | None = None
        self.off_road = False
        # Plain `dict.update` on purpose: highway-env 1.12's `utils.update_config` asserts that a
        # nested dict ("action", "observation") repeats *every* key of the default it replaces.
        settings = {
            "action": {"type": "ContinuousAction", "speed_range": list(SPEED_RANGE)},
            "duration": duration,
            "policy_frequency": policy_frequency,
            "simulation_frequency": simulation_frequency,
        }
        unknown = set(config or {}) - set(RoundaboutEnv.default_config())
        if unknown:
            raise ValueError(f"roundabout: unknown highway-env config keys {sorted(unknown)} "
                             f"(highway-env would ignore them)")
        ignored = set(config or {}) & IGNORED_CONFIG
        if ignored:
            raise ValueError(f"roundabout: config keys {sorted(ignored)} set highway-env's roundabout "
                             f"reward, which this env replaces by the exit rewards (they would be ignored)")
        npc = (config or {}).get("other_vehicles_type", f"{NPC_CLASS.__module__}.{NPC_CLASS.__name__}")
        if npc != f"{NPC_CLASS.__module__}.{NPC_CLASS.__name__}":
            raise ValueError(f"roundabout: config other_vehicles_type {npc!r} is not supported: sim_state "
                             f"stores {NPC_CLASS.__module__}.{NPC_CLASS.__name__} cars only")
        fixed = set(config or {}) & (set(settings) | {"observation"})
        if fixed:
            raise ValueError(f"roundabout: config keys {sorted(fixed)} are set by the env's own arguments "
                             f"(action and observation are fixed)")
        super().__init__(config={**settings, **(config or {})}, render_mode=render_mode)
        self._codec = SceneCodec()

    def define_spaces(self) -> None:
        super().define_spaces()
        self.observation_type = NearestVehiclesObservation(self, self.neighbours)
        self.observation_space = self.observation_type.space()

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        options = dict(options or {})
        start = options.pop("ego_start", None)
        if options:
            # highway-env's own `options["config"]` would persist into later episodes unchecked.
            raise ValueError(f"roundabout: unknown reset options {sorted(options)}; known: ['ego_start']")
        self._start = None if start is None else self._checked_start(start)
        self.exit_taken, self.off_road = None, False
        return super().reset(seed=seed)

    def env_spec(self) -> gym.envs.registration.EnvSpec:
        """How Minari (and `gym.make`) rebuilds this env."""
        return gym.envs.registration.EnvSpec(
            id="activerl/RoundaboutDriving-v0",
            entry_point="activerl.tasks.roundabout_env:RoundaboutDrivingEnv", kwargs=dict(self._kwargs))

    def sim_state(self) -> np.ndarray:
        """The whole scene as a float64 vector (layout: `activerl.tasks.roundabout_state`)."""
        return self._codec.encode(self)

    def reset_to(self, sim_state, restart_clock: bool = True) -> tuple[np.ndarray, dict]:
        """Put the env in the scene `sim_state` (from `sim_state()`); returns `(observation, info)`.

        restart_clock: start a new episode there, with the full horizon ahead (the `ResettableEnv`
        contract), as the active method does; False keeps the stored clock, so that the stored
        trajectory is replayed exactly, its truncation included."""
        frames = self.config["simulation_frequency"] // self.config["policy_frequency"]
        s = check_state(sim_state, self.horizon * frames)
        scene = self.road
        self._make_road()
        try:
            self.road.vehicles = self._codec.restore(self, s)
        except ValueError:
            self.road = scene  # a refused state leaves the env as it was
            raise
        self.vehicle = self.road.vehicles[0]
        self.steps, self.time = (0, 0) if restart_clock else (int(s[0]), float(s[1]))
        self.done = False
        self.exit_taken, self.off_road = None, False
        self.define_spaces()  # links the observation and the action to the restored ego
        obs = self.observation_type.observe()
        return obs, self._info(obs)

    def _checked_start(self, start: dict) -> dict:
        if not isinstance(start, dict):
            raise ValueError(f"roundabout: ego_start must be a dict, got {type(start).__name__}")
        unknown = set(start) - START_KEYS
        if unknown:
            raise ValueError(f"roundabout: unknown ego_start keys {sorted(unknown)}; "
                             f"known: {sorted(START_KEYS)}")
        start = {**DEFAULT_START, **start}
        lane_index = tuple(start["lane"])
        try:
            lane = self.road.network.get_lane(lane_index)
        except (KeyError, IndexError, TypeError, ValueError):
            raise ValueError(f"roundabout: ego_start lane {start['lane']!r} "
                             f"is not a lane of the roundabout") from None
        s, lat = float(start["longitudinal"]), float(start["lateral"])
        if not 0.0 <= s <= lane.length:
            raise ValueError(f"roundabout: ego_start longitudinal {s} is outside lane {lane_index}'s "
                             f"[0, {lane.length:.2f}] m")
        if abs(lat) > lane.width_at(s) / 2:
            raise ValueError(f"roundabout: ego_start lateral {lat} is off lane {lane_index} "
                             f"(half width {lane.width_at(s) / 2})")
        speed = float(start["speed"])
        if not SPEED_RANGE[0] <= speed <= SPEED_RANGE[1]:
            raise ValueError(f"roundabout: ego_start speed {speed} is outside {list(SPEED_RANGE)} m/s")
        if not math.isfinite(float(start["heading_offset"])):
            raise ValueError(f"roundabout: ego_start heading_offset {start['heading_offset']} is not finite")
        return {**start, "lane": lane_index}

    def _make_vehicles(self) -> None:
        # The parent spawns its own ego (then, with traffic, consumes the RNG for the NPCs); ours
        # replaces it at index 0, and without traffic the NPCs go.
        super()._make_vehicles()
        start = self._start
        if start is None:
            start = dict(DEFAULT_START)
            if self.start_noise:  # drawn after the NPCs, so they are the same as without noise
                start.update({key: float(self.np_random.uniform(lo, hi))
                              for key, (lo, hi) in START_NOISE.items()})
        lane = self.road.network.get_lane(start["lane"])
        s = start["longitudinal"]
        ego = self.action_type.vehicle_class(
            self.road, lane.position(s, start["lateral"]),
            heading=lane.heading_at(s) + start["heading_offset"], speed=start["speed"])
        others = [v for v in self.road.vehicles[1:]
                  if np.linalg.norm(v.position - ego.position) >= START_CLEARANCE] if self.traffic else []
        self.road.vehicles = [ego] + others
        self.vehicle = ego

    def step(self, action):
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (2,) or not np.all(np.isfinite(a)):
            raise ValueError(f"roundabout: action must be 2 finite floats [acceleration, steering], "
                             f"got {action!r}")
        return super().step(a)

    def _simulate(self, action=None) -> None:
        super()._simulate(action)
        if not self.vehicle.crashed:
            # NPCs that crashed into each other (the ego did not crash, so not into it).
            self.road.vehicles = [v for v in self.road.vehicles if v is self.vehicle or not v.crashed]
        self.exit_taken = self._exit_taken()
        position = self.vehicle.position
        # `vehicle.on_road` asks only the closest lane, and the joins between lanes leave gaps
        # (the south entry's sine ends at r = 26.1 m, past ring lane 1's edge), so ask every lane.
        self.off_road = not any(lane.on_lane(position) for lane in self.road.network.lanes_list())

    def _exit_taken(self) -> str | None:
        ego = self.vehicle
        if np.linalg.norm(ego.position) <= EXIT_RADIUS or ego.lane_index is None:
            return None
        edge = tuple(ego.lane_index[:2])
        return next((name for name, (lanes, _) in EXITS.items() if edge in lanes), None)

    # The parent's `_reward`/`_rewards` test `action in [0, 2]`, which raises for a continuous
    # action ("truth value of an array is ambiguous"), already inside reset() via `_info`.
    def _rewards(self, action) -> dict[str, float]:
        return {"exit_reward": EXITS[self.exit_taken][1] if self.exit_taken else 0.0,
                "crashed": float(self.vehicle.crashed), "off_road": float(self.off_road)}

    def _reward(self, action) -> float:
        return EXITS[self.exit_taken][1] if self.exit_taken else 0.0

    def _is_terminated(self) -> bool:
        return bool(self.exit_taken or self.vehicle.crashed or self.off_road)

    def _is_truncated(self) -> bool:
        frames = self.config["simulation_frequency"] // self.config["policy_frequency"]
        return self.steps >= self.horizon * frames  # sim frames, exact where `self.time` sums 0.2 s floats

    def _info(self, obs, action=None) -> dict:
        return {"speed": self.vehicle.speed, "crashed": self.vehicle.crashed, "off_road": self.off_road,
                "exit": self.exit_taken}
