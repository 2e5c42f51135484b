"""The active agent mu = (I, pi, beta) behind an ask/tell interface.

The same object drives the simulator `Collector` and settings without a simulator (a clinic
choosing the next patient, a robot operator): you ask where to start, which action to take
and whether to stop, and you tell it what happened.

    agent = ActiveAgent(AgentConfig(), learner, learner_state, model, model_state, buffer, seed=0)
    i = agent.propose_start(candidate_observations)     # I: index of the chosen candidate
    obs = candidate_observations[i]
    steps, reward = 0, 0.0
    while not agent.should_stop(obs, steps, reward):    # beta
        action = agent.propose_action(obs)              # pi
        next_obs, reward, terminal = run_the_trial(action)
        agent.observe(obs, action, reward, next_obs, terminal, timeout=False)
        obs, steps = next_obs, steps + 1
    agent.refit()                                       # new data -> buffer -> models, threshold

Where the agent cannot reset to a chosen state (start rule "reach", the paper's fixed initial
state distribution), the environment resets from rho and the agent first travels:

    i = agent.propose_start(candidate_observations)     # the most uncertain candidate
    target, cluster = agent.propose_travel_target(candidate_observations[i])
    travel = 0
    while not agent.travel_reached(obs, target) and travel < config.start.reach_max_steps:
        action = agent.propose_travel_action(obs, target)   # goal-conditioned policy
        ... step and `observe` as above (travel steps are interactions too) ...
    # then the loop above, from where the travel ended

Randomness comes from `seed` and can be re-derived per epoch with `reseed`, so an experiment
that resumes from a checkpoint draws exactly what an uninterrupted one would.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np

from activerl.collect.config import AgentConfig
from activerl.collect.dataset_actions import DatasetActions
from activerl.collect.goal_policy import GoalPolicy
from activerl.collect.refit import AgentState, RefitPlan, refit
from activerl.collect.start_clusters import StartClusters
from activerl.datasets.replay_buffer import ReplayBuffer
from activerl.datasets.transitions import Transitions
from activerl.learners.protocol import LearnerDef
from activerl.uncertainty.protocol import UncertaintyDef, score_in_chunks


@functools.cache
def _scoring_functions(learner: LearnerDef, model: UncertaintyDef, num_actions: int, noise_scale: float):
    """Jitted per-step functions, compiled once per (learner, model, M, beta)."""

    @jax.jit
    def policy_action(learner_state, obs):  # obs [obs_dim] -> [act_dim]
        return learner.act(learner_state, obs[None], None, True)[0]

    @jax.jit
    def noisy_policy_action(learner_state, obs, key):
        return learner.exploration_action(learner_state, obs[None], key)[0]

    @jax.jit
    def most_uncertain_action(learner_state, model_state, obs, key):
        # [1, M, act_dim]
        candidates = learner.sample_actions(learner_state, obs[None], num_actions, key, noise_scale)
        scores = model.pair_uncertainty(model_state, obs[None], candidates)[0]  # [M]
        return candidates[0, jnp.argmax(scores)]

    @jax.jit
    def state_uncertainty(model_state, obs_batch):  # [B, obs_dim] -> [B]
        return model.state_uncertainty(model_state, obs_batch)

    return policy_action, noisy_policy_action, most_uncertain_action, state_uncertainty


class ActiveAgent:
    def __init__(self, config: AgentConfig, learner: LearnerDef, learner_state, model: UncertaintyDef,
                 model_state, buffer: ReplayBuffer, seed: int, action_low=-1.0, action_high=1.0,
                 goal_policy: GoalPolicy | None = None, clusters: StartClusters | None = None,
                 dataset_actions: DatasetActions | None = None):
        if config.start.rule == "reach" and (goal_policy is None or clusters is None):
            raise ValueError("start rule 'reach' needs a `goal_policy` and `clusters` (built in the "
                             f"offline phase); got goal_policy={goal_policy!r}, clusters={clusters!r}")
        if config.exploration.rule == "dataset" and dataset_actions is None:
            raise ValueError("exploration rule 'dataset' needs `dataset_actions` (the offline data's "
                             "nearest-state lookup, `collect.dataset_actions.DatasetActions`)")
        self.config = config
        self.goal_policy, self.clusters = goal_policy, clusters
        self.dataset_actions = dataset_actions
        self.learner, self.model = learner, model
        # Everything the agent acts on, in one value: `refit` returns the next one, and the
        # experiment loop reads (and checkpoints) this one rather than keeping copies of its own.
        self.state = AgentState(learner_state, model_state, buffer)
        self.action_low = np.broadcast_to(np.asarray(action_low, np.float32), (buffer.act_dim,))
        self.action_high = np.broadcast_to(np.asarray(action_high, np.float32), (buffer.act_dim,))
        (self._policy_action, self._noisy_policy_action, self._most_uncertain_action,
         self._state_uncertainty) = _scoring_functions(
            learner, model, config.exploration.num_action_samples, float(config.exploration.noise_scale))
        self.last_state_uncertainty = float("nan")
        self.last_action_explored = False
        self._pending: list[tuple] = []
        self.reseed(seed)

    # --- randomness ---
    def reseed(self, *entropy: int) -> None:
        """Derive all of the agent's randomness from the given integers (e.g. seed, epoch)."""
        seq = np.random.SeedSequence([int(e) for e in entropy])
        self.rng = np.random.default_rng(seq)
        self._key = jax.random.PRNGKey(int(seq.generate_state(1)[0]))

    def _next_key(self) -> jax.Array:
        self._key, key = jax.random.split(self._key)
        return key

    # --- state ---
    @property
    def learner_state(self):
        return self.state.learner_state

    @property
    def model_state(self):
        return self.state.model_state

    @property
    def buffer(self) -> ReplayBuffer:
        return self.state.buffer

    @property
    def threshold(self) -> float:
        return self.state.threshold

    @threshold.setter
    def threshold(self, value: float) -> None:
        self.state = dataclasses.replace(self.state, threshold=float(value))

    def state_uncertainties(self, observations: np.ndarray, chunk: int = 8192) -> np.ndarray:
        return score_in_chunks(self._state_uncertainty, self.model_state, observations, chunk)

    def is_known(self, obs: np.ndarray) -> bool:
        """The stop rule's test: the state's uncertainty (kept in `last_state_uncertainty`) is
        below the threshold."""
        self.last_state_uncertainty = float(self.state_uncertainties(np.asarray(obs)[None])[0])
        return self.last_state_uncertainty < self.threshold

    def fit_threshold(self) -> float:
        """Threshold = a percentile of the uncertainties of the agent's own states (its buffer:
        offline data plus what it collected), never of data it does not have."""
        n = self.buffer.size
        if n == 0:  # nothing is known yet: no uncertainty stop
            self.threshold = float("-inf")
            return self.threshold
        k = min(n, self.config.termination.threshold_sample_size)
        idx = np.sort(self.rng.choice(n, size=k, replace=False))
        scores = self.state_uncertainties(self.buffer.observations[idx])
        self.threshold = float(np.percentile(scores, self.config.termination.threshold_percentile))
        return self.threshold

    # --- ask ---
    def propose_start(self, candidates: np.ndarray, scores: np.ndarray | None = None) -> int:
        """I: the index of the candidate state to start from. `scores`: the candidates'
        state_uncertainties when the caller has them already (the collector logs them)."""
        candidates = np.asarray(candidates, np.float32)
        if candidates.ndim != 2 or len(candidates) == 0:
            raise ValueError(f"Expect candidates of shape [N >= 1, obs_dim], actually: {candidates.shape}")
        if scores is not None and np.shape(scores) != (len(candidates),):
            raise ValueError(f"Expect one score per candidate, {len(candidates)}, "
                             f"actually: {np.shape(scores)}")
        if self.config.start.rule in ("active", "reach"):
            return int(np.argmax(self.state_uncertainties(candidates) if scores is None else scores))
        return int(self.rng.integers(len(candidates)))

    def propose_travel_target(self, candidate: np.ndarray) -> tuple[np.ndarray, int]:
        """Start rule "reach": a random offline state of the cluster nearest `candidate`: (state, cluster)."""
        return self.clusters.sample_target(candidate, self.rng)

    def propose_travel_action(self, obs: np.ndarray, target: np.ndarray) -> np.ndarray:
        """Start rule "reach": the goal-conditioned policy's action from `obs` towards `target`."""
        action = self.goal_policy.action(obs, target)
        if not np.all(np.isfinite(action)):
            raise FloatingPointError(f"non-finite travel action {action} in state {np.asarray(obs)} "
                                     f"towards {np.asarray(target)}")
        return np.clip(action, self.action_low, self.action_high)

    def travel_reached(self, obs: np.ndarray, target: np.ndarray) -> bool:
        """Start rule "reach": within `reach_tolerance` of `target` in goal space."""
        gap = self.goal_policy.goal_of(obs) - self.goal_policy.goal_of(target)
        return bool(np.linalg.norm(gap) <= self.config.start.reach_tolerance)

    def propose_action(self, obs: np.ndarray) -> np.ndarray:
        """pi: the action to execute in `obs`."""
        obs = jnp.asarray(obs, jnp.float32)
        rule = self.config.exploration.rule
        self.last_action_explored = False
        if rule == "random":
            self.last_action_explored = True
            return self.rng.uniform(self.action_low, self.action_high).astype(np.float32)
        if rule == "dataset":
            self.last_action_explored = True
            return np.clip(self.dataset_actions.action(np.asarray(obs)), self.action_low, self.action_high)
        if rule == "policy":
            action = self._noisy_policy_action(self.learner_state, obs, self._next_key())
        # Note: Algorithm 2 in the appendix writes `if epsilon <= Uniform(0, 1)`, which would
        # explore with probability 1 - epsilon; the text says "with probability epsilon", as here.
        elif self.rng.random() < self.config.exploration.epsilon:
            self.last_action_explored = True
            action = self._most_uncertain_action(self.learner_state, self.model_state, obs, self._next_key())
        else:
            action = self._policy_action(self.learner_state, obs)
        action = np.asarray(action, np.float32)
        if not np.all(np.isfinite(action)):
            raise FloatingPointError(f"non-finite action {action} proposed in state {np.asarray(obs)}")
        return np.clip(action, self.action_low, self.action_high)

    def should_stop(self, obs: np.ndarray, steps_taken: int, reward: float = 0.0,
                    rewarded: bool = False) -> bool:
        """beta: stop once the state `obs` is known, after at least `min_trajectory_steps` steps;
        also at the per-trajectory cap. `reward` is that of the step that reached `obs` and
        `rewarded` whether any step of this trajectory so far earned reward (the `reward_stop`
        extension reads them). (Terminal states and the horizon are the caller's to see.)"""
        known = self.is_known(obs)  # scored on every call: the collector logs the uncertainty
        term, reward_stop = self.config.termination, self.config.extensions.reward_stop
        if reward_stop == "not-after-reward" and (rewarded or reward > 0):
            return False
        cap = term.max_trajectory_steps
        if cap is not None and steps_taken >= cap:
            return True
        if term.rule == "horizon" or steps_taken < term.min_trajectory_steps:
            return False
        if reward_stop == "not-on-reward" and reward > 0:
            return False
        return known

    # --- tell ---
    def observe(self, obs, action, reward, next_obs, terminal: bool, timeout: bool) -> None:
        """Record one observed transition; `refit` moves recorded transitions into the buffer."""
        self._pending.append((np.asarray(obs, np.float32), np.asarray(action, np.float32), float(reward),
                              np.asarray(next_obs, np.float32), bool(terminal), bool(timeout)))

    def take_pending(self, first_episode_id: int) -> Transitions:
        """The recorded transitions as arrays (episode ids from the done flags), clearing them."""
        collected = self.pending_transitions(first_episode_id)
        self._pending = []
        return collected

    def pending_transitions(self, first_episode_id: int, start: int = 0) -> Transitions:
        """The recorded transitions from the `start`-th on, as arrays, keeping them recorded; their
        episode ids are those `take_pending` will give them (counted from the first recorded row)."""
        rows = self._pending
        n = len(rows)
        obs_dim, act_dim = self.buffer.obs_dim, self.buffer.act_dim
        if n <= start:
            z = np.zeros
            return Transitions(z((0, obs_dim), np.float32), z((0, act_dim), np.float32), z(0, np.float32),
                               z((0, obs_dim), np.float32), z(0, bool), z(0, bool), z(0, np.int64))
        terminals = np.array([r[4] for r in rows])
        timeouts = np.array([r[5] for r in rows])
        ends = terminals | timeouts
        episode_ids = first_episode_id + np.concatenate([[0], np.cumsum(ends[:-1])]).astype(np.int64)
        if start:
            rows, terminals, timeouts, episode_ids = (rows[start:], terminals[start:], timeouts[start:],
                                                      episode_ids[start:])
        return Transitions(
            observations=np.stack([r[0] for r in rows]), actions=np.stack([r[1] for r in rows]),
            rewards=np.array([r[2] for r in rows], np.float32),
            next_observations=np.stack([r[3] for r in rows]), terminals=terminals, timeouts=timeouts,
            episode_ids=episode_ids, source="<collected>",
        )

    def refit(self, model_steps: int = 1000, learner_steps: int = 0, progress=None) -> dict:
        """Move recorded transitions into the buffer, train the policy (`learner_steps`), refit the
        uncertainty model (`model_steps`), then recompute the threshold: `collect.refit.refit`, the
        experiment loop's own epoch path. Returns its statistics and the threshold. With an empty
        buffer (an agent without offline data that has observed nothing yet) nothing is fitted."""
        first_id = int(self.buffer.episode_ids[: self.buffer.size].max() + 1) if self.buffer.size else 0
        new = self.take_pending(first_id)
        plan = RefitPlan(learner_steps=learner_steps, model_steps=model_steps,
                         learner_key=self._next_key(), model_key=self._next_key())
        self.state, stats = refit(self.learner, self.model, self.state, new, plan,
                                  state_uncertainty=self.mean_state_uncertainty, progress=progress)
        stats = {k: v for k, v in stats.items() if not k.endswith("_metrics")}
        stats["threshold"] = self.fit_threshold()
        return stats

    def mean_state_uncertainty(self, model_state, observations: np.ndarray) -> float:
        """The mean state uncertainty of `observations` under `model_state` (a refit's before/after)."""
        return float(score_in_chunks(self._state_uncertainty, model_state, observations, 8192).mean())
