"""The active agent mu = (I, pi, beta) of the paper as one frozen config tree.

    AgentConfig
      start        I:    where a trajectory starts (N candidates from rho-hat, the most uncertain)
      exploration  pi:   how it acts (epsilon-greedy over M candidate actions, noise beta)
      termination  beta: when it stops (state uncertainty below a percentile threshold)
      extensions   our additions, measured and kept for the record (docs/findings.md); all off
                   by default, so the default tree is the paper's agent

Every config validates itself when it is built (`__post_init__` only checks, it never rewrites).
`AgentConfig.legacy_dict` gives the flat field layout of schema 1 (every committed run before the
tree); cache keys and behaviour keys are computed from it, so they did not move with the tree.
"""

from __future__ import annotations

import dataclasses
import types

from activerl.checks import at_least, in_closed, in_open, non_negative, one_of

START_RULES = ("active", "random", "rho", "reach")
EXPLORATION_RULES = ("uncertainty", "policy", "random", "dataset")
TERMINATION_RULES = ("uncertainty", "horizon")
# Where the N candidate initial states come from (extension): the full dataset's states (rho-hat,
# the paper) or N draws of the environment's own reset (rho).
CANDIDATE_SOURCES = ("rho-hat", "rho")
# How the uncertainty stop treats reward (extension): "paper" stops on a known state whatever was
# earned; "not-on-reward" never stops on a step that earned reward; "not-after-reward" stops as the
# paper does until the trajectory first earns reward, then runs to the task horizon.
REWARD_STOPS = ("paper", "not-on-reward", "not-after-reward")


@dataclasses.dataclass(frozen=True)
class StartConfig:
    """I: the initial-state selection."""

    # "active": the most uncertain of N candidates (the paper); "random": a random candidate;
    # "rho": the environment's own reset; "reach": reset from rho, then travel with a goal-conditioned
    # policy to the cluster nearest the most uncertain candidate (the paper's restricted-start variant;
    # travel steps count against the budget).
    rule: str = "active"
    # N: candidate initial states drawn from rho-hat for each trajectory.
    num_candidates: int = 20
    # "reach" only: travel ends within this goal-space distance of the target (maze: (x, y) units).
    reach_tolerance: float = 0.5
    # "reach" only: travel ends after this many steps at most; exploration begins either way.
    reach_max_steps: int = 200

    def __post_init__(self):
        one_of(self, "rule", START_RULES)
        at_least(self, "num_candidates", 1)
        non_negative(self, "reach_tolerance", "reach_max_steps")


@dataclasses.dataclass(frozen=True)
class ExplorationConfig:
    """pi: the epsilon-greedy uncertainty exploration policy."""

    # "uncertainty": epsilon-greedy uncertainty exploration (the paper); "policy": the offline policy
    # with its algorithm's usual exploration noise; "random": uniform actions; "dataset": the
    # offline action at the nearest offline state (`collect.dataset_actions`), on every step.
    rule: str = "uncertainty"
    # epsilon: probability of taking the most uncertain of the M candidate actions instead of pi(s).
    epsilon: float = 0.5
    # M: candidate actions scored per exploratory step.
    num_action_samples: int = 256
    # beta (noise): std of the Gaussian added to a deterministic policy's action to make the
    # candidates (a stochastic actor samples its own distribution instead).
    noise_scale: float = 0.3

    def __post_init__(self):
        one_of(self, "rule", EXPLORATION_RULES)
        in_closed(self, "epsilon", 0.0, 1.0)
        at_least(self, "num_action_samples", 1)
        non_negative(self, "noise_scale")


@dataclasses.dataclass(frozen=True)
class TerminationConfig:
    """beta: when a trajectory stops."""

    # "uncertainty": stop once the state's uncertainty is below the threshold (the paper);
    # "horizon": run to a terminal state or the task's time limit.
    rule: str = "uncertainty"
    # The threshold is this percentile of the state uncertainties of the agent's own data (offline
    # data plus everything collected), recomputed after every refit.
    threshold_percentile: float = 60.0
    # States subsampled from the agent's data to estimate that percentile.
    threshold_sample_size: int = 20_000
    # A trajectory runs at least this many steps before the threshold may stop it, so the collector
    # makes progress even when every candidate is known.
    min_trajectory_steps: int = 10
    # Cap on one trajectory's length (the reference code uses 200); None = the task's horizon.
    max_trajectory_steps: int | None = 200

    def __post_init__(self):
        one_of(self, "rule", TERMINATION_RULES)
        in_open(self, "threshold_percentile", 0.0, 100.0)
        at_least(self, "threshold_sample_size", 1)
        at_least(self, "min_trajectory_steps", 1)
        if self.max_trajectory_steps is not None and self.max_trajectory_steps < self.min_trajectory_steps:
            raise ValueError(f"Expect `max_trajectory_steps` >= `min_trajectory_steps` "
                             f"({self.min_trajectory_steps}) or None, actually: {self.max_trajectory_steps}")


@dataclasses.dataclass(frozen=True)
class AgentExtensions:
    """Our additions to the paper's agent. None improved the result it was built for
    (docs/findings.md: "maze2d-large-hard: why the gain does not reproduce", "The paper's early
    stop", "Restricted starts"); they stay so the committed runs that used them can be reproduced.
    The defaults switch every one off."""

    # "active" / "random" starts: where the candidates come from (CANDIDATE_SOURCES).
    candidates: str = "rho-hat"
    # "active" / "random" starts: set the candidates' velocities to zero before scoring and starting.
    start_at_rest: bool = False
    # "active" / "random" starts: the probability that a trajectory starts from rho instead.
    rho_start_fraction: float = 0.0
    # "reach" starts: travel only from a reset that is already known (else explore from there).
    travel_only_from_known: bool = False
    # "uncertainty" termination: how the stop treats reward (REWARD_STOPS).
    reward_stop: str = "paper"

    def __post_init__(self):
        one_of(self, "candidates", CANDIDATE_SOURCES)
        in_closed(self, "rho_start_fraction", 0.0, 1.0)
        one_of(self, "reward_stop", REWARD_STOPS)


# Schema-1 termination names of the reward-stop extension.
_LEGACY_TERMINATION = {"uncertainty-unrewarded": "not-on-reward",
                       "uncertainty-until-reward": "not-after-reward"}


@dataclasses.dataclass(frozen=True)
class AgentConfig:
    """mu = (I, pi, beta) and our extensions."""

    start: StartConfig = StartConfig()
    exploration: ExplorationConfig = ExplorationConfig()
    termination: TerminationConfig = TerminationConfig()
    extensions: AgentExtensions = AgentExtensions()

    def __post_init__(self):
        ext, start = self.extensions, self.start.rule
        chosen, travels = ("active", "random"), ("reach",)
        for name, default, starts in (("candidates", "rho-hat", chosen), ("start_at_rest", False, chosen),
                                      ("rho_start_fraction", 0.0, chosen),
                                      ("travel_only_from_known", False, travels)):
            if getattr(ext, name) != default and start not in starts:
                raise ValueError(f"`extensions.{name}` = {getattr(ext, name)!r} needs start rule "
                                 f"{' or '.join(map(repr, starts))}, actually: {start!r}")
        if ext.reward_stop != "paper" and self.termination.rule != "uncertainty":
            raise ValueError(f"`extensions.reward_stop` = {ext.reward_stop!r} needs termination rule "
                             f"'uncertainty', actually: {self.termination.rule!r}")

    def replace(self, **changes) -> AgentConfig:
        """A copy with fields changed by dotted name, e.g. `replace(**{"exploration.epsilon": 0.3})`."""
        parts = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        for dotted, value in changes.items():
            group, _, name = dotted.partition(".")
            if group not in parts or not name:
                raise ValueError(f"unknown agent field {dotted!r}; expect <group>.<field> with group one of "
                                 f"{', '.join(parts)}")
            parts[group] = dataclasses.replace(parts[group], **{name: value})
        return AgentConfig(**parts)

    # --- schema 1: the flat layout of the committed runs ---
    def legacy_dict(self) -> dict:
        """The schema-1 flat dict (field order as it was), which cache keys are computed from."""
        s, e, t, x = self.start, self.exploration, self.termination, self.extensions
        termination = t.rule if x.reward_stop == "paper" else {
            v: k for k, v in _LEGACY_TERMINATION.items()}[x.reward_stop]
        return {"start": s.rule, "num_candidates": s.num_candidates, "start_at_rest": x.start_at_rest,
                "candidates": x.candidates, "rho_start_fraction": x.rho_start_fraction,
                "exploration": e.rule, "epsilon": e.epsilon, "num_action_samples": e.num_action_samples,
                "noise_scale": e.noise_scale, "termination": termination,
                "threshold_percentile": t.threshold_percentile,
                "threshold_sample_size": t.threshold_sample_size,
                "min_trajectory_steps": t.min_trajectory_steps,
                "max_trajectory_steps": t.max_trajectory_steps,
                "reach_tolerance": s.reach_tolerance, "reach_max_steps": s.reach_max_steps,
                "travel_only_from_known": x.travel_only_from_known}

    @staticmethod
    def from_legacy_dict(d: dict) -> AgentConfig:
        """Read a schema-1 flat dict (a committed run's `agent`)."""
        known = set(AgentConfig().legacy_dict())
        unknown = set(d) - known
        if unknown:
            raise ValueError(f"schema-1 agent config has unknown field(s) {sorted(unknown)}; "
                             f"known: {sorted(known)}")
        g = {**AgentConfig().legacy_dict(), **d}.get
        termination = g("termination")
        reward_stop = _LEGACY_TERMINATION.get(termination, "paper")
        return AgentConfig(
            start=StartConfig(g("start"), g("num_candidates"), g("reach_tolerance"), g("reach_max_steps")),
            exploration=ExplorationConfig(g("exploration"), g("epsilon"), g("num_action_samples"),
                                          g("noise_scale")),
            termination=TerminationConfig("uncertainty" if reward_stop != "paper" else termination,
                                          g("threshold_percentile"), g("threshold_sample_size"),
                                          g("min_trajectory_steps"), g("max_trajectory_steps")),
            extensions=AgentExtensions(g("candidates"), g("start_at_rest"), g("rho_start_fraction"),
                                       g("travel_only_from_known"), reward_stop),
        )

    @staticmethod
    def from_dict(d: dict) -> AgentConfig:
        """Read the nested (schema 2) dict that `dataclasses.asdict` writes."""
        groups = {"start": StartConfig, "exploration": ExplorationConfig, "termination": TerminationConfig,
                  "extensions": AgentExtensions}
        unknown = set(d) - set(groups)
        if unknown:
            raise ValueError(f"agent config has unknown group(s) {sorted(unknown)}; known: {sorted(groups)}")
        return AgentConfig(**{k: _build(cls, d.get(k, {}), f"agent.{k}") for k, cls in groups.items()})


def _build(cls, params: dict, where: str):
    fields = {f.name for f in dataclasses.fields(cls)}
    unknown = set(params) - fields
    if unknown:
        raise ValueError(f"`{where}` has no field(s) {sorted(unknown)}; known: {sorted(fields)}")
    return cls(**params)


# The agent of a run without early stopping: every trajectory runs to a terminal or the task's time
# limit (the baselines' rule; for the active agent a diagnostic, not the paper's method).
NO_EARLY_STOP = types.MappingProxyType({"termination.rule": "horizon",
                                        "termination.max_trajectory_steps": None})
