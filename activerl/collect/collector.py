"""Spend an epoch's budget of environment steps exactly, one trajectory after another.

Each trajectory: pick a start (I), `reset_to` it (or `reset` for rho), act with pi until
beta stops it, the episode terminates, the horizon or the per-trajectory cap is reached, or
the budget runs out. Flags on the last transition of a trajectory:

| why it stopped          | terminals | timeouts |
|-------------------------|-----------|----------|
| the MDP terminated      | True      | False    |
| horizon / cap / known   | False     | True     |
| budget exhausted (cut)  | False     | True     |
"""

from __future__ import annotations

import dataclasses

import numpy as np

from activerl.collect.agent import ActiveAgent
from activerl.datasets.transitions import Transitions
from activerl.tasks.base import ResettableEnv, Task


@dataclasses.dataclass
class TrajectoryRecord:
    start_observation: list[float]
    start_uncertainty: float  # of the chosen start, under the model used to choose it
    candidates_max_uncertainty: float | None  # None when the start came from rho
    candidates_median_uncertainty: float | None
    length: int
    stop_reason: str  # "known", "terminal", "horizon", "cap", "budget"
    episode_return: float
    explored_steps: int  # steps whose action came from the exploration rule
    mean_uncertainty: float  # state uncertainty along the trajectory
    final_uncertainty: float
    threshold: float

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


class Collector:
    def __init__(self, task: Task, env: ResettableEnv, agent: ActiveAgent):
        self.task, self.env, self.agent = task, env, agent

    def _start(self) -> tuple[np.ndarray, float | None, float | None]:
        agent = self.agent
        if agent.config.start == "rho":
            obs, _ = self.env.reset(seed=int(agent.rng.integers(2**31)))
            return obs, None, None
        sims, cand_obs = self.task.candidate_states(agent.rng, agent.config.num_candidates)
        scores = agent.state_uncertainties(cand_obs)
        index = agent.propose_start(cand_obs)
        obs, _ = self.env.reset_to(sims[index])
        return obs, float(scores.max()), float(np.median(scores))

    def collect(self, budget: int, first_episode_id: int) -> tuple[Transitions, list[TrajectoryRecord]]:
        """Exactly `budget` transitions (never more), with episode ids from `first_episode_id`."""
        if budget <= 0:
            raise ValueError(f"Expect `budget` to be positive, actually: {budget}")
        agent = self.agent
        records: list[TrajectoryRecord] = []
        sim_states: list[np.ndarray] = []
        remaining = budget
        cap = agent.config.max_trajectory_steps
        while remaining > 0:
            obs, cand_max, cand_median = self._start()
            start_obs = np.asarray(obs, np.float64)
            agent.should_stop(obs, 0)  # scores the start; never stops before min_trajectory_steps >= 1
            uncertainties = [agent.last_state_uncertainty]
            steps, ret, explored, reason = 0, 0.0, 0, None
            while reason is None:
                action = agent.propose_action(obs)
                explored += agent.last_action_explored
                sim_states.append(self.env.sim_state())
                next_obs, reward, terminated, truncated, _ = self.env.step(action)
                steps += 1
                remaining -= 1
                ret += float(reward)
                if terminated:
                    reason = "terminal"
                elif truncated:
                    reason = "horizon"
                elif remaining == 0:
                    reason = "budget"
                elif agent.should_stop(next_obs, steps):
                    reason = "cap" if cap is not None and steps >= cap else "known"
                else:
                    uncertainties.append(agent.last_state_uncertainty)
                agent.observe(obs, action, reward, next_obs, terminal=terminated,
                              timeout=reason is not None and not terminated)
                obs = next_obs
            records.append(TrajectoryRecord(
                start_observation=[float(x) for x in start_obs],
                start_uncertainty=uncertainties[0],
                candidates_max_uncertainty=cand_max,
                candidates_median_uncertainty=cand_median,
                length=steps,
                stop_reason=reason,
                episode_return=ret,
                explored_steps=int(explored),
                mean_uncertainty=float(np.mean(uncertainties)),
                final_uncertainty=agent.last_state_uncertainty,
                threshold=agent.threshold,
            ))
        collected = agent.take_pending(first_episode_id)
        collected = dataclasses.replace(collected, sim_states=np.stack(sim_states), source="<collected>")
        return collected, records
