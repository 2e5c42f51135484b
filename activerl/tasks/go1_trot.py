"""A scripted trot for the Go1 env (`activerl.tasks.go1_env`): the flat-ground behaviour policy.

Gait (../shared/notes/go1-recipe.md section 2): the diagonal pairs (FL, RR) and (FR, RL) swing in
turn, a cycle of 0.4 s with duty 0.5. Each foot is planned in the body frame, relative to its hip:
- stance: the foot moves at -(1.6 v + w x r), v the commanded velocity and w the yaw rate;
- swing: a cycloid from lift-off to the next touchdown, 0.08 m high; the touchdown point is
  half a stride ahead of the foot's rest point, plus 0.1 v_y sideways against drift;
- height: feet 0.27 m below the hips, each leg lengthened by 0.3 (tilt x lever arm) to level the
  trunk;
- heading: the yaw rate w = 2 (yaw at reset - yaw) - 0.3 w_z holds the course.
Joint targets come from the legs' analytic inverse kinematics; the action is their offset from the
home pose over the env's 0.25 scale, plus Gaussian noise of `noise` if asked.

It reads the simulator (the trunk's pose and velocity), not the observation.
"""

from __future__ import annotations

import math

import numpy as np

from activerl.tasks.go1_env import ACTION_BOUND, ACTION_SCALE, POLICY_DT, Go1TerrainEnv

PERIOD = 0.4  # [s] gait cycle
STRIDE_GAIN = 1.6  # stance feet move at this times the commanded speed (they slip and lag)
CLEARANCE = 0.08  # [m] swing height
STANCE_DEPTH = 0.27  # [m] feet below the hips
HEADING_GAIN, YAW_DAMPING = 2.0, 0.3
LATERAL_GAIN = 0.1  # [s] touchdown shift per m/s of sideways drift
LEVEL_GAIN = 0.3
THIGH, CALF = 0.213, 0.213  # [m] link lengths
ABDUCTION_OFFSET = 0.08  # [m] hip joint to the leg's plane
# The abduction joints' (x, y) on the trunk: FL, FR, RL, RR.
HIPS = np.array([[0.1881, 0.04675], [0.1881, -0.04675], [-0.1881, 0.04675], [-0.1881, -0.04675]])
SIDES = np.array([1.0, -1.0, 1.0, -1.0])  # left legs' planes lie at +y
PAIR = np.array([0, 1, 1, 0])  # FL and RR swing first


def leg_ik(foot: np.ndarray, side: float) -> tuple[float, float, float]:
    """Joint angles (abduction, thigh, calf) that put a leg's foot at `foot` (x, y, z), relative to
    its abduction joint in the body frame; `side` +1 for a left leg, -1 for a right one."""
    x, y, z = foot
    d = side * ABDUCTION_OFFSET
    leg = -math.sqrt(max(y * y + z * z - d * d, 1e-6))  # the foot's height in the leg's plane
    abduction = math.atan2(z, y) - math.atan2(leg, d)
    r2 = min(x * x + leg * leg, (THIGH + CALF - 1e-4) ** 2)
    knee = math.acos(max(-1.0, min(1.0, (THIGH ** 2 + CALF ** 2 - r2) / (2 * THIGH * CALF))))
    calf = -(math.pi - knee)
    thigh = math.atan2(-x, -leg) - calf / 2  # equal links: the foot's direction halves the knee
    return abduction, thigh, calf


class TrotPolicy:
    """Trots `env` (a `Go1TerrainEnv`, possibly wrapped) at `speed` m/s forward. Call `reset()`
    after each `env.reset` / `reset_to`, then `act()` for each step."""

    def __init__(self, env, speed: float = 0.5, noise: float = 0.0, seed: int | None = None):
        self.env: Go1TerrainEnv = env.unwrapped
        if not (math.isfinite(speed) and math.isfinite(noise) and noise >= 0):
            raise ValueError(f"TrotPolicy: speed and noise must be finite, noise >= 0; got {speed}, {noise}")
        self.speed, self.noise = float(speed), float(noise)
        self.rng = np.random.default_rng(seed)
        self.reset()

    def reset(self) -> None:
        """Start the gait cycle and hold the current heading."""
        self._k = 0
        self._yaw0 = self._yaw()
        rest = np.zeros((4, 3))
        rest[:, 1] = SIDES * ABDUCTION_OFFSET
        rest[:, 2] = -STANCE_DEPTH
        self._rest = rest
        self._liftoff = rest.copy()  # where each foot started its current phase
        self._swing = None

    def _yaw(self) -> float:
        w, x, y, z = self.env.data.qpos[3:7]
        return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))

    def act(self) -> np.ndarray:
        d = self.env.data
        quat = d.qpos[3:7]
        w, qx, qy, qz = quat
        # Body-frame velocity and gravity (R^T of the world ones).
        rot = np.array([[1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - w * qz), 2 * (qx * qz + w * qy)],
                        [2 * (qx * qy + w * qz), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - w * qx)],
                        [2 * (qx * qz - w * qy), 2 * (qy * qz + w * qx), 1 - 2 * (qx * qx + qy * qy)]])
        velocity = rot.T @ d.qvel[0:3]
        gravity = -rot[2]
        yaw_error = math.remainder(self._yaw0 - self._yaw(), 2 * math.pi)
        yaw_rate = HEADING_GAIN * yaw_error - YAW_DAMPING * d.qvel[5]

        cycle = round(PERIOD / POLICY_DT)  # policy steps per gait cycle
        phase = ((self._k + 1) % cycle) / cycle  # the targets are for the end of the coming step
        swing = (phase < 0.5) == (PAIR == 0)  # [4] which legs are in the air
        s = (phase % 0.5) * 2  # progress through the current half cycle, 0..1
        if self._swing is None or np.any(swing != self._swing):  # a new half cycle: remember the starts
            self._liftoff = self._targets if self._swing is not None else self._rest.copy()
            self._swing = swing
        half = PERIOD / 2
        feet = np.empty((4, 3))
        for leg in range(4):
            r = HIPS[leg] + self._rest[leg, :2]
            foot_velocity = -STRIDE_GAIN * np.array([self.speed, 0.0]) - yaw_rate * np.array([-r[1], r[0]])
            start = self._liftoff[leg, :2]
            if swing[leg]:
                land = self._rest[leg, :2] - foot_velocity * half / 2
                land[1] += LATERAL_GAIN * velocity[1]
                u = s - math.sin(2 * math.pi * s) / (2 * math.pi)  # cycloid
                feet[leg, :2] = start + (land - start) * u
                lift = CLEARANCE * (1 - math.cos(2 * math.pi * s)) / 2
            else:
                feet[leg, :2] = start + foot_velocity * half * s
                lift = 0.0
            level = LEVEL_GAIN * (gravity[0] * HIPS[leg, 0] + gravity[1] * HIPS[leg, 1])
            feet[leg, 2] = -STANCE_DEPTH + lift - level
        self._targets = feet
        self._k += 1
        q = np.array([leg_ik(feet[leg], SIDES[leg]) for leg in range(4)]).ravel()
        action = (q - self.env.home) / ACTION_SCALE
        if self.noise:
            action = action + self.noise * self.rng.standard_normal(action.shape)
        return np.clip(action, -ACTION_BOUND, ACTION_BOUND).astype(np.float32)
