"""Spend an epoch's budget of environment steps exactly, one trajectory after another.

Each trajectory: pick a start (I), `reset_to` it (or `reset` for rho), act with pi until
beta stops it, the episode terminates, the horizon or the per-trajectory cap is reached, or
the budget runs out. Under the "reach" start rule the trajectory begins with `reset` (rho) and a
travel phase: the goal-conditioned policy heads for a state of the cluster nearest the most
uncertain candidate until it is within `reach_tolerance` or `reach_max_steps` have passed; its
steps are ordinary transitions of the trajectory (budget-counted, collected, flagged alike).
Flags on the last transition of a trajectory:

| why it stopped          | terminals | timeouts |
|-------------------------|-----------|----------|
| the MDP terminated      | True      | False    |
| horizon / cap / known   | False     | True     |
| budget exhausted (cut)  | False     | True     |

With an `Interleave`, the learner also trains every few steps on what was collected so far, so the
policy changes within the collection, as in the paper's online (from-scratch) loop.
"""

from __future__ import annotations

import dataclasses
import typing

import numpy as np

from activerl.collect.agent import ActiveAgent
from activerl.datasets.transitions import Transitions
from activerl.tasks.base import ResettableEnv, Task


@dataclasses.dataclass
class TrajectoryRecord:
    start_observation: list[float]
    start_uncertainty: float  # of the chosen start (reach: where exploration began), under the model
    candidates_max_uncertainty: float | None  # None when the start came from rho
    candidates_median_uncertainty: float | None
    length: int  # all steps, travel included
    stop_reason: str  # "known", "terminal", "horizon", "cap", "budget"
    episode_return: float
    explored_steps: int  # steps whose action came from the exploration rule
    mean_uncertainty: float  # state uncertainty along the trajectory
    final_uncertainty: float
    threshold: float
    # "reach" start rule only (else 0 / None): steps of the travel phase, the target state, its
    # cluster, and whether the tolerance was reached (False: the cap or the episode ended it).
    travel_steps: int = 0
    travel_target: list[float] | None = None
    travel_cluster: int | None = None
    travel_reached: bool | None = None

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


@dataclasses.dataclass(frozen=True)
class Interleave:
    """Learner updates during a collection: after every `every` steps, and after the last, the
    collector hands the rows collected since the previous call to `train(rows, steps_so_far)`,
    which may change the agent's policy for the steps that follow (the paper's online loop)."""

    every: int
    train: typing.Callable[[Transitions, int], None]


class Collector:
    def __init__(self, task: Task, env: ResettableEnv, agent: ActiveAgent):
        self.task, self.env, self.agent = task, env, agent
        self._sim_states: list[np.ndarray] = []  # of the collection in progress
        self._interleave: Interleave | None = None
        self._handed = 0  # rows of the collection in progress already handed to `_interleave.train`
        self._first_id = self._budget = 0

    def _start(self) -> tuple[np.ndarray, float | None, float | None, tuple[np.ndarray, int] | None]:
        """(observation, candidates' max and median uncertainty, travel (target, cluster) or None)."""
        agent = self.agent
        # the fraction's draw only when it is on, so runs without it keep their random stream
        start, ext = agent.config.start, agent.config.extensions
        from_rho = start.rule == "rho" or (
            ext.rho_start_fraction > 0 and agent.rng.random() < ext.rho_start_fraction)
        if from_rho:
            return self._reset_from_rho(), None, None, None
        if start.rule == "reach":
            obs = self._reset_from_rho()
            if ext.travel_only_from_known and not agent.is_known(obs):
                return obs, None, None, None  # already somewhere unknown: explore from here
        if ext.candidates == "rho":
            sims, cand_obs = self._reset_candidates(start.num_candidates)
        else:
            sims, cand_obs = self.task.candidate_states(agent.rng, start.num_candidates)
        if ext.start_at_rest:
            sims, cand_obs = self.task.at_rest(sims, cand_obs)
        scores = agent.state_uncertainties(cand_obs)
        index = agent.propose_start(cand_obs, scores)
        if start.rule == "reach":
            travel = agent.propose_travel_target(cand_obs[index])
            return obs, float(scores.max()), float(np.median(scores)), travel
        obs, _ = self.env.reset_to(sims[index])
        return obs, float(scores.max()), float(np.median(scores)), None

    def _reset_candidates(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """n draws of the environment's own reset (AgentConfig.extensions.candidates = "rho"):
        (sim_states, observations)."""
        sims, observations = [], []
        for _ in range(n):
            observations.append(self._reset_from_rho())
            sims.append(self.env.sim_state())
        return np.stack(sims), np.stack(observations)

    def _reset_from_rho(self) -> np.ndarray:
        """The environment's own reset, seeded from the agent's stream: the first observation."""
        obs, _ = self.env.reset(seed=int(self.agent.rng.integers(2**31)))
        return obs

    def _step(self, obs, action, remaining: int) -> tuple[np.ndarray, float, bool, str | None]:
        """One environment step: (next_obs, reward, terminated, why the trajectory must end or None).
        The caller records the transition once it knows whether it stops there."""
        self._sim_states.append(self.env.sim_state())
        next_obs, reward, terminated, truncated, _ = self.env.step(action)
        reason = ("terminal" if terminated else "horizon" if truncated
                  else "budget" if remaining == 1 else None)
        return next_obs, float(reward), bool(terminated), reason

    def _observed(self) -> None:
        """After each recorded step: hand the rows since the last call on to `_interleave.train`
        when `every` more have been collected or the budget is spent."""
        done = len(self._sim_states)
        il = self._interleave
        if il is None or (done % il.every and done < self._budget):
            return
        rows = self.agent.pending_transitions(self._first_id, start=self._handed)
        rows = dataclasses.replace(rows, sim_states=np.stack(self._sim_states[self._handed:]))
        self._handed = done
        il.train(rows, done)

    def collect(self, budget: int, first_episode_id: int,
                interleave: Interleave | None = None) -> tuple[Transitions, list[TrajectoryRecord]]:
        """Exactly `budget` transitions (never more), with episode ids from `first_episode_id`; with
        `interleave`, the learner trains on them while they are collected (see `Interleave`)."""
        if budget <= 0:
            raise ValueError(f"Expect `budget` to be positive, actually: {budget}")
        if interleave is not None and interleave.every < 1:
            raise ValueError(f"Expect `interleave.every` >= 1, actually: {interleave.every}")
        agent = self.agent
        records: list[TrajectoryRecord] = []
        self._sim_states = []
        self._interleave, self._handed, self._first_id, self._budget = interleave, 0, first_episode_id, budget
        remaining = budget
        cap = agent.config.termination.max_trajectory_steps
        while remaining > 0:
            obs, cand_max, cand_median, travel = self._start()
            start_obs = np.asarray(obs, np.float64)
            ret, reason, travel_steps, reached = 0.0, None, 0, None

            # --- Travel ("reach" only): towards the target, until near it or capped ---
            if travel is not None:
                target = travel[0]
                reached = agent.travel_reached(obs, target)
                while not reached and reason is None and travel_steps < agent.config.start.reach_max_steps:
                    action = agent.propose_travel_action(obs, target)
                    next_obs, reward, terminated, reason = self._step(obs, action, remaining)
                    travel_steps, remaining, ret = travel_steps + 1, remaining - 1, ret + reward
                    reached = agent.travel_reached(next_obs, target)
                    agent.observe(obs, action, reward, next_obs, terminal=terminated,
                                  timeout=reason is not None and not terminated)
                    self._observed()
                    obs = next_obs

            # --- Explore with pi until beta (or the episode, the cap, the budget) stops ---
            agent.should_stop(obs, 0)  # scores the start; never stops before min_trajectory_steps >= 1
            uncertainties = [agent.last_state_uncertainty]
            steps, explored, rewarded = 0, 0, False
            while reason is None:
                action = agent.propose_action(obs)
                explored += agent.last_action_explored
                next_obs, reward, terminated, reason = self._step(obs, action, remaining)
                steps, remaining, ret = steps + 1, remaining - 1, ret + reward
                rewarded = rewarded or reward > 0
                if reason is None and agent.should_stop(next_obs, steps, reward, rewarded):
                    reason = "cap" if cap is not None and steps >= cap else "known"
                elif reason is None:
                    uncertainties.append(agent.last_state_uncertainty)
                agent.observe(obs, action, reward, next_obs, terminal=terminated,
                              timeout=reason is not None and not terminated)
                self._observed()
                obs = next_obs
            records.append(TrajectoryRecord(
                start_observation=[float(x) for x in start_obs],
                start_uncertainty=uncertainties[0],
                candidates_max_uncertainty=cand_max,
                candidates_median_uncertainty=cand_median,
                length=travel_steps + steps,
                stop_reason=reason,
                episode_return=ret,
                explored_steps=int(explored),
                mean_uncertainty=float(np.mean(uncertainties)),
                final_uncertainty=agent.last_state_uncertainty,
                threshold=agent.threshold,
                travel_steps=travel_steps,
                travel_target=None if travel is None else [float(x) for x in travel[0]],
                travel_cluster=None if travel is None else int(travel[1]),
                travel_reached=reached,
            ))
        collected = agent.take_pending(first_episode_id)
        collected = dataclasses.replace(collected, sim_states=np.stack(self._sim_states),
                                        source="<collected>")
        self._interleave = None
        return collected, records
