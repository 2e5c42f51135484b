"""How well a walking-ant policy follows its commanded direction (`ant_walker_env`).

Episodes of the training task, stepped in lockstep, measured three ways:

    speed          mean speed along the commanded direction (m/s) over every step taken
    healthy share  the share of episodes that reach the horizon without an unhealthy end
    turning        at each direction change (every `resample_every` steps), the steps until the
                   ant moves within `turn_tolerance_deg` of the new direction, its heading being
                   that of its torso's (x, y) displacement over the last `heading_window` steps
                   (0.5 s: one gait cycle or so, so the body's sway does not count as heading);
                   reported as the share that turned within `turn_within` steps, the median
                   turn, and the mean heading error over the second half of each direction's
                   block (the steady walk)

A change counts only if the ant was alive at it; one whose block ends (or whose episode does)
before the ant turns counts as not turned.
"""

from __future__ import annotations

import numpy as np

from activerl.tasks.ant_walker_env import HORIZON, RESAMPLE_EVERY, AntWalkerEnv
from activerl.tasks.behavior_policy import BehaviorPolicy

TURN_WITHIN = 30  # steps (3 s): the headline "turns to a new direction within N steps"
TURN_TOLERANCE_DEG = 30.0
HEADING_WINDOW = 5  # steps


def _angle_deg(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Unsigned angle between 2-vectors [..., 2] (NaN where u is zero)."""
    cos = (u * v).sum(-1) / (np.linalg.norm(u, axis=-1) * np.linalg.norm(v, axis=-1))
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def walk(policy: BehaviorPolicy, seeds: list[int], rng: np.random.Generator | None = None,
         horizon: int = HORIZON, resample_every: int = RESAMPLE_EVERY) -> dict:
    """One episode per seed: per-step arrays xy [E, T + 1, 2] (before the first step, then after
    each), directions [E, T, 2] (each step's command), rewards [E, T] and lengths [E];
    deterministic actions unless `rng` is given."""
    envs = [AntWalkerEnv(horizon, resample_every) for _ in seeds]
    n = len(seeds)
    xy, dirs, rewards = np.zeros((n, horizon + 1, 2)), np.zeros((n, horizon, 2)), np.zeros((n, horizon))
    lengths, terminated = np.zeros(n, np.int64), np.zeros(n, bool)
    obs = np.zeros((n, envs[0].observation_space.shape[0]), np.float32)
    for i, (env, seed) in enumerate(zip(envs, seeds, strict=True)):
        obs[i], info = env.reset(seed=seed)
        xy[i, 0] = info["xy"]
    alive = np.ones(n, bool)
    for t in range(horizon):
        actions = policy.act(obs, rng)
        for i in np.flatnonzero(alive):
            obs[i], rewards[i, t], term, trunc, info = envs[i].step(actions[i])
            xy[i, t + 1], dirs[i, t] = info["xy"], info["direction"]
            lengths[i] = t + 1
            terminated[i] = term
            alive[i] = not (term or trunc)
        if not alive.any():
            break
    return {"xy": xy, "directions": dirs, "rewards": rewards, "lengths": lengths, "terminated": terminated}


def walker_metrics(rollout: dict, resample_every: int = RESAMPLE_EVERY, turn_within: int = TURN_WITHIN,
                   turn_tolerance_deg: float = TURN_TOLERANCE_DEG,
                   heading_window: int = HEADING_WINDOW) -> dict:
    """The module's measures of a `walk` rollout, as plain floats (JSON-ready)."""
    xy, dirs, lengths = rollout["xy"], rollout["directions"], rollout["lengths"]
    returns = np.array([rollout["rewards"][i, :n].sum() for i, n in enumerate(lengths)])
    turns, steady = [], []  # steps to turn per change (inf: did not); steady heading errors per block
    for i, n in enumerate(lengths):
        for start in range(0, int(n), resample_every):
            end = min(start + resample_every, int(n))  # the block's steps are start .. end - 1
            ts = np.arange(start + heading_window, end + 1)  # xy[t]: after step t - 1
            err = _angle_deg(xy[i, ts] - xy[i, ts - heading_window], dirs[i, start])
            if start > 0:
                ok = np.flatnonzero(err <= turn_tolerance_deg)
                turns.append(float(ts[ok[0]] - start) if len(ok) else np.inf)
            half = ts >= start + resample_every // 2
            if end - start == resample_every and half.any():  # a whole block: its second half
                steady.append(float(np.nanmean(err[half])))
    turns = np.array(turns)
    turned = turns[np.isfinite(turns)]
    return {
        "episodes": len(lengths),
        "return_mean": float(returns.mean()), "return_std": float(returns.std()),
        "returns": [float(r) for r in returns],
        "speed_mean": float(rollout["rewards"].sum() / max(int(lengths.sum()), 1)),
        "healthy_share": float(np.mean(~rollout["terminated"])),
        "length_mean": float(lengths.mean()),
        "direction_changes": len(turns),
        # the share of changes after which the ant walked the new way within `turn_within` steps
        "turned_within_share": float(np.mean(turns <= turn_within)) if len(turns) else None,
        "turned_share": float(len(turned) / len(turns)) if len(turns) else None,
        "turn_steps_median": float(np.median(turned)) if len(turned) else None,
        "turn_steps_p90": float(np.percentile(turned, 90)) if len(turned) else None,
        "steady_heading_error_deg": float(np.mean(steady)) if steady else None,
        "settings": {"turn_within": turn_within, "turn_tolerance_deg": turn_tolerance_deg,
                     "heading_window": heading_window, "resample_every": resample_every},
    }


def evaluate_walker(policy: BehaviorPolicy, seeds: list[int], rng: np.random.Generator | None = None,
                    horizon: int = HORIZON) -> dict:
    """`walker_metrics` of one `walk` episode per seed."""
    return walker_metrics(walk(policy, seeds, rng, horizon))
