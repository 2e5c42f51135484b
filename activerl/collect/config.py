"""The active agent's knobs: mu = (I, pi, beta) of the paper, one frozen dataclass."""

from __future__ import annotations

import dataclasses
import types

START_RULES = ("active", "random", "rho", "reach")
# Where the N candidate initial states come from: the full dataset's states (rho-hat, the paper),
# or N draws of the environment's own reset (rho: our diagnostic, starts at the evaluation's own
# start distribution while keeping the choice among candidates).
CANDIDATE_SOURCES = ("rho-hat", "rho")
EXPLORATION_RULES = ("uncertainty", "policy", "random")
TERMINATION_RULES = ("uncertainty", "uncertainty-unrewarded", "uncertainty-until-reward", "horizon")
# The agent overrides of a run without early stopping: every trajectory runs to a terminal or the
# task's time limit (the baselines' rule; for the active agent a diagnostic, not the paper's method).
NO_EARLY_STOP = types.MappingProxyType({"termination": "horizon", "max_trajectory_steps": None})


@dataclasses.dataclass(frozen=True)
class AgentConfig:
    # I: "active" starts at the most uncertain of `num_candidates` states drawn from rho-hat
    # (the paper), "random" at a random one of them, "rho" from the original reset. "reach"
    # cannot reset to a chosen state: it resets from rho and travels with a goal-conditioned
    # policy to a random state of the cluster nearest the most uncertain candidate (the paper's
    # fixed-initial-state variant), then explores; travel steps count against the budget.
    start: str = "active"
    # N: candidate initial states drawn from rho-hat for each trajectory.
    num_candidates: int = 20
    # "active" / "random" only: set the candidates' velocities to zero before scoring and starting
    # (rho-hat's states move at the data's speed, rho's resets are at rest; our diagnostic, maze2d).
    start_at_rest: bool = False
    # "active" / "random" only: CANDIDATE_SOURCES; resets cost no environment steps.
    candidates: str = "rho-hat"
    # "active" / "random" only: the probability that a trajectory starts from the environment's
    # own reset (rho) instead of the chosen candidate (our extension: on maze2d-large-hard the
    # active starts collect no trajectory that leaves the data's region for the goal, which the
    # evaluation's starts there need; 0.5 did not help there, RESULTS.md, session 22).
    rho_start_fraction: float = 0.0
    # pi: "uncertainty" = epsilon-greedy uncertainty exploration (the paper); "policy" = the
    # offline policy with its algorithm's usual exploration noise; "random" = uniform actions.
    exploration: str = "uncertainty"
    # Probability of taking the most uncertain of the M candidate actions instead of pi(s).
    epsilon: float = 0.5
    # M: candidate actions scored per exploratory step.
    num_action_samples: int = 256
    # beta of the paper: scale of the Gaussian added to a deterministic policy's action to
    # make candidates (stochastic actors sample their own distribution instead).
    noise_scale: float = 0.3
    # beta (termination): "uncertainty" stops a trajectory once its state is known
    # (uncertainty below the threshold; the paper); "uncertainty-unrewarded" likewise, except
    # on a step that earned reward (> 0), so a trajectory is not stopped while it is at a
    # sparse goal, however familiar (our extension: the paper's rule leaves the learner few
    # transitions around the goal); "uncertainty-until-reward" stops as the paper does (on
    # `known` or at the cap) until the trajectory first earns reward, and from then on runs to
    # the task horizon (our extension: the paper's many short trajectories cover the starts, and
    # one that finds a sparse goal records staying there, overshooting and coming back, which
    # neither the paper's rule nor "uncertainty-unrewarded" keeps); "horizon" runs to the task
    # horizon. With dense positive rewards both extensions never stop on `known`.
    termination: str = "uncertainty"
    # The threshold is this percentile of the state uncertainties of the agent's own data
    # (offline data plus everything collected), recomputed after every refit.
    threshold_percentile: float = 60.0
    # States subsampled from the agent's data to estimate that percentile.
    threshold_sample_size: int = 20_000
    # A trajectory always runs at least this many steps before the threshold may stop it, so
    # the collector makes progress even when every candidate is already known.
    min_trajectory_steps: int = 10
    # Cap on one trajectory's length (the reference code uses 200); None = task horizon.
    max_trajectory_steps: int | None = 200
    # "reach" only: travel ends once the goal-space distance (maze: the (x, y) distance) to the
    # target is at most this, or after `reach_max_steps` steps; exploration begins either way.
    # `min_trajectory_steps` and `max_trajectory_steps` count exploration steps only.
    reach_tolerance: float = 0.5
    reach_max_steps: int = 200
    # "reach" only: travel only when rho's reset is known (uncertainty below the threshold, the
    # stop rule's test); from an unknown reset the exploration begins where the agent is (our
    # extension: on maze2d-large-hard rho puts most resets in the pruned region, which the travel
    # to an offline state walks back out of; rho starts with the uncertainty exploration learn there).
    travel_only_from_known: bool = False

    def validate(self) -> None:
        """Raise a ValueError naming the first bad field."""
        if self.start not in START_RULES:
            raise ValueError(f"unknown start rule {self.start!r}; known: {', '.join(START_RULES)}")
        if self.exploration not in EXPLORATION_RULES:
            raise ValueError(
                f"unknown exploration {self.exploration!r}; known: {', '.join(EXPLORATION_RULES)}"
            )
        if self.termination not in TERMINATION_RULES:
            raise ValueError(
                f"unknown termination {self.termination!r}; known: {', '.join(TERMINATION_RULES)}"
            )
        if self.candidates not in CANDIDATE_SOURCES:
            raise ValueError(f"unknown `candidates` {self.candidates!r}; "
                             f"known: {', '.join(CANDIDATE_SOURCES)}")
        # options that only some start rules use: those of the candidates a start is chosen from
        # (the rules that start at one), and the travel's (the rule that travels)
        chosen, travels = ("active", "random"), ("reach",)
        for name, value, default, starts in (("candidates", self.candidates, "rho-hat", chosen),
                                             ("start_at_rest", self.start_at_rest, False, chosen),
                                             ("rho_start_fraction", self.rho_start_fraction, 0.0, chosen),
                                             ("travel_only_from_known", self.travel_only_from_known, False,
                                              travels)):
            if value != default and self.start not in starts:
                raise ValueError(f"`{name}` = {value!r} needs start {' or '.join(map(repr, starts))}, "
                                 f"actually: {self.start!r}")
        if not 0.0 <= self.rho_start_fraction <= 1.0:
            raise ValueError(f"Expect `rho_start_fraction` in [0, 1], actually: {self.rho_start_fraction}")
        if not 0.0 <= self.epsilon <= 1.0:
            raise ValueError(f"Expect `epsilon` in [0, 1], actually: {self.epsilon}")
        if self.num_candidates < 1:
            raise ValueError(f"Expect `num_candidates` >= 1, actually: {self.num_candidates}")
        if self.num_action_samples < 1:
            raise ValueError(f"Expect `num_action_samples` >= 1, actually: {self.num_action_samples}")
        if self.noise_scale < 0:
            raise ValueError(f"Expect `noise_scale` >= 0, actually: {self.noise_scale}")
        if not 0.0 <= self.threshold_percentile <= 100.0:
            raise ValueError(
                f"Expect `threshold_percentile` in [0, 100], actually: {self.threshold_percentile}"
            )
        if self.min_trajectory_steps < 1:
            raise ValueError(
                f"Expect `min_trajectory_steps` >= 1 (a trajectory must spend budget), "
                f"actually: {self.min_trajectory_steps}"
            )
        if self.max_trajectory_steps is not None and self.max_trajectory_steps < self.min_trajectory_steps:
            raise ValueError(
                f"Expect `max_trajectory_steps` >= `min_trajectory_steps` ({self.min_trajectory_steps}), "
                f"actually: {self.max_trajectory_steps}"
            )
        if not self.reach_tolerance >= 0:
            raise ValueError(f"Expect `reach_tolerance` >= 0, actually: {self.reach_tolerance}")
        if self.reach_max_steps < 0:
            raise ValueError(f"Expect `reach_max_steps` >= 0, actually: {self.reach_max_steps}")
        if self.threshold_sample_size < 1:
            raise ValueError(
                f"Expect `threshold_sample_size` >= 1, actually: {self.threshold_sample_size}"
            )
