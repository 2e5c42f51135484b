"""Policy evaluation on the original MDP: episodes from rho, stepped in lockstep so the policy
is called once per time step on the whole batch of observations."""

from __future__ import annotations

import functools

import jax
import numpy as np

from activerl.learners.protocol import LearnerDef
from activerl.tasks.base import Task


@functools.cache
def jitted_policy(learner: LearnerDef):
    """The deterministic policy of `learner`, jitted once per learner."""
    return jax.jit(lambda state, obs: learner.act(state, obs, None, True))


def evaluate(task: Task, learner: LearnerDef, state, n_episodes: int, seed: int) -> np.ndarray:
    """Undiscounted returns of `n_episodes` episodes, each reset from rho with its own seed."""
    if n_episodes <= 0:
        raise ValueError(f"Expect `n_episodes` to be positive, actually: {n_episodes}")
    policy = jitted_policy(learner)
    envs = [task.make_env() for _ in range(n_episodes)]
    obs = np.stack([env.reset(seed=seed * 100_003 + i)[0] for i, env in enumerate(envs)])
    returns = np.zeros(n_episodes)
    alive = np.ones(n_episodes, bool)
    for t in range(task.horizon):
        actions = np.asarray(policy(state, obs.astype(np.float32)))
        if not np.all(np.isfinite(actions)):
            bad = int(np.flatnonzero(~np.isfinite(actions).all(-1))[0])
            raise FloatingPointError(
                f"{task.name}: non-finite action {actions[bad]} in evaluation episode {bad}, step {t}"
            )
        for i in np.flatnonzero(alive):
            o, r, terminated, truncated, _ = envs[i].step(actions[i])
            obs[i] = o
            returns[i] += r
            if terminated or truncated:
                alive[i] = False
        if not alive.any():
            break
    for env in envs:
        env.close()
    return returns
