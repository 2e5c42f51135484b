"""Small, fully controlled stand-ins for a task, a learner and an uncertainty model, so the
collector's bookkeeping can be tested exactly and fast (no training, tiny jit graphs).

World: a point on a line, obs = sim_state = [x]; an action a in [-1, 1] moves x by 0.1 * a.
Uncertainty of a state is `scale * x` (so "known" means small x); of a pair it is the action.
"""

from __future__ import annotations

import gymnasium as gym
import jax.numpy as jnp
import numpy as np

from activerl.datasets.transitions import Transitions
from activerl.learners.protocol import LearnerDef
from activerl.tasks.base import ReferenceReturns, ResettableEnv, Task
from activerl.uncertainty.protocol import UncertaintyDef


class LineEnv(ResettableEnv):
    def __init__(self, horizon: int, terminal_x: float | None = None, start_x: float = 0.0):
        self.horizon, self.terminal_x, self.start_x = horizon, terminal_x, start_x
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (1,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.x, self.t, self.resets = 0.0, 0, 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return self.reset_to(np.array([self.start_x]))

    def reset_to(self, sim_state):
        self.x, self.t = float(np.asarray(sim_state)[0]), 0
        self.resets += 1
        return np.array([self.x], np.float32), {}

    def sim_state(self):
        return np.array([self.x])

    def step(self, action):
        self.x += 0.1 * float(np.clip(action[0], -1, 1))
        self.t += 1
        terminated = self.terminal_x is not None and self.x >= self.terminal_x
        return np.array([self.x], np.float32), float(self.x > 0.5), terminated, self.t >= self.horizon, {}


class LineTask(Task):
    name, family, obs_dim, act_dim, sim_dim = "line", "test", 1, 1, 1

    def __init__(self, horizon=50, terminal_x=None, pool=None):
        self.horizon, self.terminal_x = horizon, terminal_x
        self.pool = np.linspace(-1, 1, 41) if pool is None else np.asarray(pool, float)

    def make_env(self, seed=None):
        return LineEnv(self.horizon, self.terminal_x)

    def offline_dataset(self):
        return self.candidate_pool()

    def candidate_pool(self):
        x = self.pool[:, None].astype(np.float32)
        n = len(x)
        return Transitions(x, np.zeros((n, 1), np.float32), np.zeros(n, np.float32), x, np.zeros(n, bool),
                           np.ones(n, bool), np.arange(n), sim_states=x.astype(np.float64))

    @property
    def reference_returns(self):
        return ReferenceReturns(0.0, 1.0, "test")


def line_learner(drift: float = 1.0) -> LearnerDef:
    """Deterministic policy: always push with `drift`; candidates spread evenly over [-1, 1]."""

    def act(state, obs, key=None, deterministic=True):
        return jnp.full((obs.shape[0], 1), drift * state["gain"])

    def sample_actions(state, obs, m, key, noise_scale):
        return jnp.broadcast_to(jnp.linspace(-1.0, 1.0, m)[None, :, None], (obs.shape[0], m, 1))

    def exploration_action(state, obs, key):
        return act(state, obs)

    def unused(*a, **k):
        raise NotImplementedError("not used by the collector")

    return LearnerDef("line", dict, init=unused, update=unused, train=unused, act=act,
                      sample_actions=sample_actions, exploration_action=exploration_action,
                      begin_finetune=unused, save=unused, load=unused, stochastic=False)


def line_model(pair_prefers: float = 1.0) -> UncertaintyDef:
    """State uncertainty = scale * x; pair uncertainty = pair_prefers * action (argmax picks the
    largest action when positive)."""

    def state_uncertainty(state, obs):
        return state["scale"] * obs[:, 0]

    def pair_uncertainty(state, obs, actions):
        return pair_prefers * actions[..., 0]

    def unused(*a, **k):
        raise NotImplementedError("not used by the collector")

    return UncertaintyDef("line", dict, init=unused, fit=unused, state_uncertainty=state_uncertainty,
                          pair_uncertainty=pair_uncertainty, save=unused, load=unused)


LEARNER_STATE = {"gain": jnp.asarray(1.0)}
MODEL_STATE = {"scale": jnp.asarray(1.0)}


def agent_config(**fields):
    """An AgentConfig from `<group>__<field>` keywords, e.g.
    `agent_config(start__rule="random", exploration__epsilon=0.0)`."""
    from activerl.collect.config import AgentConfig

    return AgentConfig().replace(**{k.replace("__", "."): v for k, v in fields.items()})
