"""A roundabout scene as one float64 vector, so a dataset row can be reset to and driven on exactly.

`encode_scene(env)` reads everything that decides the next steps of a `RoundaboutDrivingEnv`:
the env's clock, and for the ego and every other car its kinematics, lanes, route and the
IDM / MOBIL internals; `restore_scene(env, state)` rebuilds that scene on a fresh road. Driving
the restored scene with the same actions gives bit-identical observations (highway-env draws no
random numbers after the spawn: `Road.np_random` only feeds the spawn and `randomize_behavior`).

Layout (`STATE_DIM` floats; Minari stores the first `HEADER_DIM` as `infos/qpos` and the vehicle
slots as `infos/qvel`, names that mean nothing more here):

| columns                           | what                                                          |
|-----------------------------------|---------------------------------------------------------------|
| 0                                 | steps: simulation frames since the episode began (integer)    |
| 1                                 | time: the env's policy clock [s]                              |
| 2                                 | vehicles on the road, the ego first (1..MAX_VEHICLES)        |
| 3 + k * VEHICLE_DIM + f           | field f of `VEHICLE_FIELDS` of vehicle k (0 = the ego)        |

Unused slots are zero. A lane is (from, to, id) with the nodes as indexes into `NODES`; -1 means
none (the ego has no target lane, timer or route). A route is stored as its first leg and its
destination: highway-env's routes are `plan_route_to` plans, the first leg then the shortest path
to the destination with lane id None, and `next_lane` only drops legs from the front, so the rest
follows; a route that does not have that form is refused rather than stored wrongly.
"""

from __future__ import annotations

import math

import numpy as np
from highway_env.vehicle.behavior import IDMVehicle

# Every node of highway-env's roundabout network, sorted: a node is stored as its index here.
NODES = ("ee", "eer", "ees", "ex", "exr", "exs", "ne", "ner", "nes", "nx", "nxr", "nxs",
         "se", "ser", "ses", "sx", "sxr", "sxs", "we", "wer", "wes", "wx", "wxr", "wxs")
NODE_CODE = {name: i for i, name in enumerate(NODES)}
# highway-env's RoundaboutEnv spawns 4 IDM cars (pruning only removes some), plus the ego.
MAX_VEHICLES = 5
HEADER = ("steps", "time", "vehicles")
VEHICLE_FIELDS = (
    "x", "y", "heading", "speed",
    "lane_from", "lane_to", "lane_id",
    "target_from", "target_to", "target_id", "target_speed",
    "timer", "delta", "lane_change", "crashed",
    "steering", "acceleration",
    "impact_set", "impact_x", "impact_y",
    "route_from", "route_to", "route_id", "route_destination",
)
HEADER_DIM = len(HEADER)
VEHICLE_DIM = len(VEHICLE_FIELDS)
STATE_DIM = HEADER_DIM + MAX_VEHICLES * VEHICLE_DIM
F = {name: i for i, name in enumerate(VEHICLE_FIELDS)}
NPC_CLASS = IDMVehicle  # the only other-vehicle type whose internals this layout holds


def _lane_codes(lane_index) -> tuple[float, float, float]:
    if lane_index is None:
        return -1.0, -1.0, -1.0
    a, b, i = lane_index
    return float(NODE_CODE[a]), float(NODE_CODE[b]), -1.0 if i is None else float(i)


def _lane_index(codes, what: str) -> tuple | None:
    a, b, i = (int(c) for c in codes)
    if a == -1 and b == -1:
        return None
    if not (0 <= a < len(NODES) and 0 <= b < len(NODES)) or i < -1:
        raise ValueError(f"roundabout state: {what} codes {[a, b, i]} name no lane "
                         f"(nodes are 0..{len(NODES) - 1}, lane id -1 or more)")
    return NODES[a], NODES[b], None if i == -1 else i


class SceneCodec:
    """`encode` / `restore` on an env's road; the routes it re-plans are cached (the network is fixed)."""

    def __init__(self):
        self._routes: dict[tuple, tuple] = {}

    def _planned(self, network, first: tuple, destination: str) -> tuple:
        """The route `plan_route_to` gives from lane `first` to `destination`, as a tuple."""
        key = (first, destination)
        if key not in self._routes:
            path = network.shortest_path(first[1], destination) if first[1] != destination else []
            self._routes[key] = (first, *((path[i], path[i + 1], None) for i in range(len(path) - 1)))
        return self._routes[key]

    def encode(self, env) -> np.ndarray:
        vehicles = env.road.vehicles
        if not vehicles or vehicles[0] is not env.vehicle:
            raise ValueError("roundabout state: the ego must be the road's first vehicle")
        if len(vehicles) > MAX_VEHICLES:
            raise ValueError(f"roundabout state: {len(vehicles)} vehicles on the road, the layout holds "
                             f"{MAX_VEHICLES} (highway-env's 4 spawned cars and the ego)")
        out = np.zeros(STATE_DIM, np.float64)
        out[:HEADER_DIM] = env.steps, env.time, len(vehicles)
        for k, v in enumerate(vehicles):
            row = out[HEADER_DIM + k * VEHICLE_DIM: HEADER_DIM + (k + 1) * VEHICLE_DIM]
            if k and type(v) is not NPC_CLASS:
                raise ValueError(f"roundabout state: vehicle {k} is a {type(v).__name__}; the layout holds "
                                 f"{NPC_CLASS.__name__} cars only")
            row[0], row[1] = v.position
            row[2], row[3] = v.heading, v.speed
            row[4:7] = _lane_codes(v.lane_index)
            row[F["crashed"]] = v.crashed
            row[F["steering"]], row[F["acceleration"]] = v.action["steering"], v.action["acceleration"]
            if v.impact is not None:
                row[F["impact_set"]] = 1.0
                row[F["impact_x"]], row[F["impact_y"]] = v.impact
            if k == 0:
                row[7:10] = -1.0
                row[F["route_from"]:] = -1.0
                continue
            row[7:10] = _lane_codes(v.target_lane_index)
            row[F["target_speed"]], row[F["timer"]], row[F["delta"]] = v.target_speed, v.timer, v.DELTA
            row[F["lane_change"]] = v.enable_lane_change
            route = v.route
            if not route:
                row[F["route_from"]:] = -1.0
                continue
            first, destination = tuple(route[0]), route[-1][1]
            if tuple(map(tuple, route)) != self._planned(env.road.network, first, destination):
                raise ValueError(f"roundabout state: vehicle {k}'s route {route} is not a plan_route_to "
                                 f"plan to {destination!r}; the layout cannot hold it")
            row[F["route_from"]:F["route_destination"]] = _lane_codes(first)
            row[F["route_destination"]] = NODE_CODE[destination]
        return out

    def restore(self, env, state: np.ndarray) -> list:
        """The vehicles of `state` on `env.road` (the ego first); the header is the caller's."""
        n = int(state[2])
        road = env.road
        vehicles = []
        for k in range(n):
            row = state[HEADER_DIM + k * VEHICLE_DIM: HEADER_DIM + (k + 1) * VEHICLE_DIM]
            cls = env.action_type.vehicle_class if k == 0 else NPC_CLASS
            v = cls(road, row[0:2], heading=float(row[2]), speed=float(row[3]))
            lane = _lane_index(row[4:7], f"vehicle {k}'s lane")
            if lane is None:
                raise ValueError(f"roundabout state: vehicle {k} has no lane")
            v.lane_index, v.lane = lane, self._lane(road.network, lane, k)
            v.crashed = bool(row[F["crashed"]])
            v.action = {"steering": float(row[F["steering"]]), "acceleration": float(row[F["acceleration"]])}
            v.impact = row[F["impact_x"]:F["impact_y"] + 1].copy() if row[F["impact_set"]] else None
            if k:
                target = _lane_index(row[7:10], f"vehicle {k}'s target lane")
                if target is None:
                    raise ValueError(f"roundabout state: vehicle {k} has no target lane")
                self._lane(road.network, target, k)
                v.target_lane_index = target
                v.target_speed = float(row[F["target_speed"]])
                v.timer = float(row[F["timer"]])
                v.DELTA = float(row[F["delta"]])
                v.enable_lane_change = bool(row[F["lane_change"]])
                first = _lane_index(row[F["route_from"]:F["route_destination"]], f"vehicle {k}'s route")
                if first is None:
                    v.route = []
                else:
                    code = int(row[F["route_destination"]])
                    if not 0 <= code < len(NODES):
                        raise ValueError(f"roundabout state: vehicle {k}'s route destination {code} "
                                         f"is no node (0..{len(NODES) - 1})")
                    v.route = list(self._planned(road.network, first, NODES[code]))
            vehicles.append(v)
        return vehicles

    @staticmethod
    def _lane(network, lane_index: tuple, k: int):
        try:
            return network.get_lane(lane_index)
        except (KeyError, IndexError, TypeError):
            raise ValueError(f"roundabout state: vehicle {k}'s lane {lane_index} is not a lane of the "
                             f"roundabout") from None


def check_state(state, horizon_frames: int) -> np.ndarray:
    """`state` as a float64 vector of `STATE_DIM`, or ValueError naming what is wrong with it."""
    s = np.asarray(state, dtype=np.float64)
    if s.shape != (STATE_DIM,):
        raise ValueError(f"roundabout: `sim_state` must have shape ({STATE_DIM},) (see "
                         f"activerl.tasks.roundabout_state), got shape {s.shape}")
    if not np.all(np.isfinite(s)):
        raise ValueError(f"roundabout: `sim_state` must be finite; columns "
                         f"{np.flatnonzero(~np.isfinite(s)).tolist()} are not")
    steps, n = s[0], s[2]
    if steps != math.floor(steps) or not 0 <= steps < horizon_frames:
        raise ValueError(f"roundabout: `sim_state` steps {steps} must be an integer in [0, {horizon_frames})")
    if n != math.floor(n) or not 1 <= n <= MAX_VEHICLES:
        raise ValueError(f"roundabout: `sim_state` vehicle count {n} must be an integer in "
                         f"[1, {MAX_VEHICLES}]")
    codes = [F[f] for f in VEHICLE_FIELDS if f.startswith(("lane_", "target_", "route_"))
             and f not in ("lane_change", "target_speed")]
    for k in range(int(n)):
        row = s[HEADER_DIM + k * VEHICLE_DIM: HEADER_DIM + (k + 1) * VEHICLE_DIM]
        bad = [VEHICLE_FIELDS[c] for c in codes if row[c] != math.floor(row[c])]
        if bad:
            raise ValueError(f"roundabout: `sim_state` vehicle {k}'s codes {bad} must be integers")
    return s
