"""A route-following driver for the roundabout: from the ego's lane to a chosen exit.

The route is the road network's shortest path to the exit, on ring lane 1 (the outer, 24 m
lane), sampled as a 0.5 m polyline. Steering is pure pursuit (look-ahead 3 + 0.3 v m) inverted
for highway-env's kinematic bicycle model; speed is a PI loop to 8 m/s whose reference drops to
0.8 (gap - 6 m) behind any car ahead whose track over the next 2 s (at constant speed along its
own route) meets the route. Cars behind are ignored: yielding to them deadlocks with the IDM
cars that follow the ego.

It reads the simulator (the ego and the other cars), not the observation.
"""

from __future__ import annotations

import math

import numpy as np
from highway_env.road.lane import CircularLane

from activerl.tasks.roundabout_env import EXIT_NODES, RING_RADII, RoundaboutDrivingEnv

CRUISE_SPEED = 8.0  # [m/s]
POLYLINE_STEP = 0.5  # [m]
LOOKAHEAD_BASE, LOOKAHEAD_PER_SPEED = 3.0, 0.3  # [m], [s]; 4 + 0.6 v cuts the entry's corner off-road
WHEELBASE = 5.0  # highway-env's Vehicle.LENGTH, the bicycle model's length
MAX_STEERING = math.pi / 4  # ContinuousAction's steering range
MAX_ACCELERATION = 5.0  # ContinuousAction's acceleration range
SPEED_GAIN, SPEED_INTEGRAL_GAIN = 1.5, 0.3  # [1/s], [1/s^2]
YIELD_GAIN, YIELD_STANDOFF = 0.8, 6.0  # v_ref <= 0.8 (gap - 6 m)
YIELD_PREDICTIONS = (0.0, 0.5, 1.0, 1.5, 2.0)  # [s]: where the other cars are, and will be
YIELD_WIDTH = 2.5  # [m]: a car this close to the route is on it
YIELD_RANGE = 40.0  # [m] of route ahead that is checked
RING_LANE = len(RING_RADII) - 1


class RouteExpert:
    """Drives `env` (a `RoundaboutDrivingEnv`, possibly wrapped) to `exit` ("east", "north",
    "west" or "south"). Call `reset()` after each `env.reset`, then `act()` for each step."""

    def __init__(self, env, exit: str):
        if exit not in EXIT_NODES:
            raise ValueError(f"RouteExpert: unknown exit {exit!r}; known: {', '.join(EXIT_NODES)}")
        self.env: RoundaboutDrivingEnv = env.unwrapped
        self.exit = exit
        self.path = np.zeros((0, 2))
        self._index = 0
        self._integral = 0.0

    def reset(self) -> None:
        """Plan the route from the ego's current lane and clear the speed loop's integral."""
        self.path = self._route_polyline()
        self._index = 0
        self._integral = 0.0

    def _route_polyline(self) -> np.ndarray:
        ego = self.env.vehicle
        network = self.env.road.network
        start, end, _ = ego.lane_index
        nodes = [start, *network.shortest_path(end, EXIT_NODES[self.exit])]
        if len(nodes) < 2 or nodes[-1] != EXIT_NODES[self.exit]:
            raise ValueError(f"RouteExpert: no route from lane {ego.lane_index} to the {self.exit} exit")
        lanes = []
        for a, b in zip(nodes[:-1], nodes[1:], strict=True):
            parallel = network.graph[a][b]
            lanes.append(parallel[min(RING_LANE, len(parallel) - 1)])
        # The entries and exits join the ring 12 degrees from its nodes, 2 m outside ring lane 1: a
        # straight jump between lane ends cuts the corner off the road. So a ring lane runs on (on its
        # circle) to abeam the exit's start, and after an entry the ring begins abeam the entry's end.
        spans = [[0.0, lane.length] for lane in lanes]
        for i in range(len(lanes) - 1):
            tail, head = lanes[i].position(spans[i][1], 0.0), lanes[i + 1].position(0.0, 0.0)
            if np.linalg.norm(tail - head) > 1.0:
                if isinstance(lanes[i], CircularLane):
                    spans[i][1] = lanes[i].local_coordinates(head)[0]
                elif isinstance(lanes[i + 1], CircularLane):
                    spans[i + 1][0] = lanes[i + 1].local_coordinates(tail)[0]
        points = [lane.position(s, 0.0) for lane, (a, b) in zip(lanes, spans, strict=True)
                  for s in np.arange(a, b, POLYLINE_STEP)]
        path = np.asarray(points)
        # Start at the point nearest the ego (it may start mid-lane).
        return path[int(np.argmin(np.linalg.norm(path - ego.position, axis=1))):]

    def act(self) -> np.ndarray:
        ego = self.env.vehicle
        dt = 1.0 / self.env.config["policy_frequency"]
        # Track the route's nearest point, searching forward from the last one.
        window = self.path[self._index:self._index + 80]
        self._index += int(np.argmin(np.linalg.norm(window - ego.position, axis=1)))
        speed = max(ego.speed, 0.0)

        lookahead = LOOKAHEAD_BASE + LOOKAHEAD_PER_SPEED * speed
        target = self.path[min(self._index + int(lookahead / POLYLINE_STEP), len(self.path) - 1)]
        offset = target - ego.position
        alpha = math.atan2(offset[1], offset[0]) - ego.heading
        distance = max(float(np.linalg.norm(offset)), 1e-6)
        curvature = 2.0 * math.sin(alpha) / distance
        # highway-env's bicycle: yaw rate = v sin(beta) / (L / 2) with tan(beta) = tan(delta) / 2.
        beta = math.asin(float(np.clip(curvature * WHEELBASE / 2.0, -1.0, 1.0)))
        steering = math.atan(2.0 * math.tan(beta))

        v_ref = min(CRUISE_SPEED, self._yield_speed())
        error = v_ref - speed
        self._integral = float(np.clip(self._integral + error * dt, -5.0, 5.0))
        acceleration = SPEED_GAIN * error + SPEED_INTEGRAL_GAIN * self._integral
        return np.clip(np.array([acceleration / MAX_ACCELERATION, steering / MAX_STEERING], np.float32),
                       -1.0, 1.0)

    def _yield_speed(self) -> float:
        ego = self.env.vehicle
        route = self.path[self._index:self._index + int(YIELD_RANGE / POLYLINE_STEP)]
        heading = np.array([math.cos(ego.heading), math.sin(ego.heading)])
        # Only cars ahead of the ego now: yielding to a faster follower stops both.
        others = [v for v in self.env.road.vehicles
                  if v is not ego and float(np.dot(v.position - ego.position, heading)) > 0.0]
        if not others or len(route) < 2:
            return CRUISE_SPEED
        # Each car's predicted track as segments between consecutive prediction times, so that a car
        # that crosses the route between two of them (an entering car merging to the inner lane) counts.
        track = self._predicted_positions(others)  # (times, cars, 2)
        a, b = track[:-1, :, None, :], track[1:, :, None, :]  # (segments, cars, 1, 2)
        ab = b - a
        u = np.clip(np.sum((route - a) * ab, axis=-1) / np.maximum(np.sum(ab * ab, axis=-1), 1e-9), 0.0, 1.0)
        distance = np.linalg.norm(a + u[..., None] * ab - route, axis=-1).min(axis=(0, 1))  # per route point
        on_route = np.flatnonzero(distance[1:] < YIELD_WIDTH)
        if on_route.size == 0:
            return CRUISE_SPEED
        gap = float(on_route[0] + 1) * POLYLINE_STEP
        return max(YIELD_GAIN * (gap - YIELD_STANDOFF), 0.0)

    def _predicted_positions(self, others) -> np.ndarray:
        """(times, cars, 2): where each car is at each of `YIELD_PREDICTIONS`, at constant speed along
        its planned route (a straight line through an entry's curve misses the ring it merges into)."""
        out = np.empty((len(YIELD_PREDICTIONS), len(others), 2))
        for j, v in enumerate(others):
            out[:, j] = [v.position if t == 0 else self._along_route(v, v.speed * t)
                         for t in YIELD_PREDICTIONS]
        return out

    def _along_route(self, vehicle, distance: float) -> np.ndarray:
        """The point `distance` ahead of `vehicle` on its route's lane centres. Not highway-env's
        `predict_trajectory_constant_speed`: 1.12 keeps the current lane id into a road with fewer
        lanes (ring lane 1 into an exit) and raises IndexError."""
        network = self.env.road.network
        lane_index = vehicle.lane_index
        route = list(getattr(vehicle, "route", None) or [])
        edges = [r[:2] for r in route]
        following = route[edges.index(lane_index[:2]) + 1:] if lane_index[:2] in edges else []
        lane = network.get_lane(lane_index)
        s = lane.local_coordinates(vehicle.position)[0] + distance
        for a, b, _ in following:
            if s <= lane.length:
                break
            s -= lane.length
            parallel = network.graph[a][b]
            lane = parallel[min(lane_index[2], len(parallel) - 1)]
        return lane.position(s, 0.0)
