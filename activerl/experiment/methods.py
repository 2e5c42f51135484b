"""Methods are presets of one loop: what the active agent does and which model scores.

| method          | start I  | exploration pi        | termination beta | model          |
|-----------------|----------|-----------------------|------------------|----------------|
| offline         | -        | - (no new data)       | -                | -              |
| finetune        | rho      | offline policy + noise| horizon          | representation |
| rnd             | rho      | uncertainty (RND)     | horizon          | rnd            |
| active (= A+U)  | active   | uncertainty           | uncertainty      | representation |
| I+R / I+P / I+U | rho      | random / policy / unc.| uncertainty      | representation |
| A+R / A+P / A+U | active   | random / policy / unc.| uncertainty      | representation |
| active-<metric> | as active, with the ensemble's metric max / mean / min / var           |
| restricted      | reach    | uncertainty           | uncertainty      | representation |

`restricted` is the paper's "fixed initial state distribution" variant (appendix): the agent
may only reset from rho, so each trajectory first travels with a goal-conditioned TD3+BC policy
to a random offline state of the cluster (Louvain, over a kNN graph of the offline states)
nearest the most uncertain candidate, then explores as `active` does. Its goal policy and
clusters are built once in the offline phase and cached beside the offline learner.

Note: the paper does not say how the ablations terminate; here all six keep the uncertainty
threshold of the full method, so only the named component changes. Under `finetune` and
`rnd` the model is only used to log how novel the collected states were.
"""

from __future__ import annotations

import dataclasses

from activerl.collect.config import AgentConfig

METRICS = ("max", "mean", "min", "var")


@dataclasses.dataclass(frozen=True)
class Method:
    name: str
    collects: bool  # False: the offline policy only (evaluated once)
    start: str = "active"
    exploration: str = "uncertainty"
    termination: str = "uncertainty"
    model: str = "representation"  # the uncertainty model the agent scores with
    metric: str | None = None  # overrides the model's metric (the metric ablation)

    def agent_overrides(self) -> dict:
        out = {"start": self.start, "exploration": self.exploration, "termination": self.termination}
        if self.termination == "horizon":
            out["max_trajectory_steps"] = None  # the baselines have no early stop at all
        return out


def _build() -> dict[str, Method]:
    methods = {
        "offline": Method("offline", collects=False),
        "finetune": Method("finetune", True, start="rho", exploration="policy", termination="horizon"),
        "rnd": Method("rnd", True, start="rho", exploration="uncertainty", termination="horizon",
                      model="rnd"),
        "active": Method("active", True),
        "restricted": Method("restricted", True, start="reach"),
    }
    for s_code, start in (("I", "rho"), ("A", "active")):
        for p_code, exploration in (("R", "random"), ("P", "policy"), ("U", "uncertainty")):
            name = f"{s_code}+{p_code}"
            methods[name] = Method(name, True, start=start, exploration=exploration)
    for metric in METRICS:
        methods[f"active-{metric}"] = Method(f"active-{metric}", True, metric=metric)
    return methods


METHODS = _build()


def get_method(name: str) -> Method:
    if name not in METHODS:
        raise ValueError(f"unknown method {name!r}; known: {', '.join(METHODS)}")
    return METHODS[name]


def family_agent_defaults(family: str, stochastic_actor: bool) -> dict:
    """Exploration defaults of the paper's appendix (epsilon, beta)."""
    if stochastic_actor:  # IQL tasks: no added noise, the policy's own samples
        return {"epsilon": 0.3, "noise_scale": 0.0}
    if family == "maze2d":
        return {"epsilon": 0.5, "noise_scale": 0.3}
    return {"epsilon": 0.25, "noise_scale": 0.1}  # locomotion and the rest


def make_agent_config(method: Method, family: str, stochastic_actor: bool, **overrides) -> AgentConfig:
    fields = {**family_agent_defaults(family, stochastic_actor), **method.agent_overrides(), **overrides}
    cfg = AgentConfig(**fields)
    cfg.validate()
    return cfg
