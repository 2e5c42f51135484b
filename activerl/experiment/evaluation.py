"""Policy evaluation on the original MDP: episodes from rho, stepped in lockstep so the policy
is called once per time step on the whole batch of observations.

Where the env reports `info["success"]` (maze2d: inside the goal radius), each episode also
records whether it ever reached the goal and whether it ended there: a maze2d score can fall
from ~90 to ~0 between epochs while every episode still reaches the goal (the policy then
comes to rest just outside the reward radius), and only these two fractions tell the cases
apart.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import numpy as np

from activerl.learners.protocol import LearnerDef
from activerl.tasks.base import Task


@functools.cache
def jitted_policy(learner: LearnerDef):
    """The deterministic policy of `learner`, jitted once per learner."""
    return jax.jit(lambda state, obs: learner.act(state, obs, None, True))


@dataclasses.dataclass(frozen=True)
class Episodes:
    returns: np.ndarray  # [N] undiscounted returns
    reached_goal: np.ndarray | None  # [N] bool: success at some step (None: the env reports none)
    ended_at_goal: np.ndarray | None  # [N] bool: success at the last step
    # [N] per `Task.episode_fields` name: its `info` value at each episode's last step
    last_info: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)

    def outcome_summary(self) -> dict:
        """The fractions of episodes that reached the goal and ended there ({} without one), and
        the mean of each `last_info` field as `eval_<name>`."""
        out = {f"eval_{k}": float(np.mean(v)) for k, v in self.last_info.items()}
        if self.reached_goal is None:
            return out
        return {"goal_reached_fraction": float(self.reached_goal.mean()),
                "goal_ended_fraction": float(self.ended_at_goal.mean()), **out}


def reset_seed(seed: int, episode: int) -> int:
    """The reset seed of evaluation episode `episode` of an evaluation seeded `seed`."""
    return seed * 100_003 + episode


def evaluate(task: Task, learner: LearnerDef, state, n_episodes: int, seed: int) -> np.ndarray:
    """Undiscounted returns of `n_episodes` episodes, each reset from rho with its own seed."""
    return evaluate_episodes(task, learner, state, n_episodes, seed).returns


def evaluate_episodes(task: Task, learner: LearnerDef, state, n_episodes: int, seed: int) -> Episodes:
    """`evaluate`, with each episode's goal outcome where the env reports one."""
    if n_episodes <= 0:
        raise ValueError(f"Expect `n_episodes` to be positive, actually: {n_episodes}")
    policy = jitted_policy(learner)
    envs = [task.make_env() for _ in range(n_episodes)]
    obs = np.stack([env.reset(seed=reset_seed(seed, i))[0] for i, env in enumerate(envs)])
    returns = np.zeros(n_episodes)
    alive = np.ones(n_episodes, bool)
    reached, success = np.zeros(n_episodes, bool), np.zeros(n_episodes, bool)
    reports_success = False
    last_info = {k: np.full(n_episodes, np.nan) for k in task.episode_fields}
    for t in range(task.horizon):
        actions = np.asarray(policy(state, obs.astype(np.float32)))
        if not np.all(np.isfinite(actions)):
            bad = int(np.flatnonzero(~np.isfinite(actions).all(-1))[0])
            raise FloatingPointError(
                f"{task.name}: non-finite action {actions[bad]} in evaluation episode {bad}, step {t}"
            )
        for i in np.flatnonzero(alive):
            o, r, terminated, truncated, info = envs[i].step(actions[i])
            obs[i] = o
            returns[i] += r
            if "success" in info:
                reports_success = True
                success[i] = bool(info["success"])
                reached[i] |= success[i]
            if terminated or truncated:
                alive[i] = False
                for k in last_info:
                    if k not in info:
                        raise KeyError(f"{task.name}: the last step's info has no {k!r} "
                                       f"(Task.episode_fields); it has {sorted(info)}")
                    last_info[k][i] = float(info[k])
        if not alive.any():
            break
    for env in envs:
        env.close()
    if not reports_success:
        return Episodes(returns, None, None, last_info)
    return Episodes(returns, reached, success, last_info)
