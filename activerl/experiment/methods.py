"""Methods are presets of one loop: what the active agent does and which model scores.

| method          | start I  | exploration pi        | termination beta | model          |
|-----------------|----------|-----------------------|------------------|----------------|
| offline         | -        | - (no new data)       | -                | -              |
| finetune        | rho      | offline policy + noise| horizon          | representation |
| rnd             | rho      | uncertainty (RND)     | horizon          | rnd            |
| active (= A+U)  | active   | uncertainty           | uncertainty      | representation |
| I+R / I+P / I+U / I+O | rho    | random / policy / unc. / data | uncertainty | representation |
| A+R / A+P / A+U / A+O | active | random / policy / unc. / data | uncertainty | representation |
| D+R / D+P / D+U / D+O | random | random / policy / unc. / data | uncertainty | representation |
| active-<metric> | as active, with the ensemble's metric max / mean / min / var           |
| restricted      | reach    | uncertainty           | uncertainty      | representation |
| online-td3      | rho      | policy + noise        | horizon          | representation |
| online-active   | active   | uncertainty           | uncertainty      | representation |

`restricted` is the paper's "fixed initial state distribution" variant (appendix): the agent
may only reset from rho, so each trajectory first travels with a goal-conditioned TD3+BC policy
to a random offline state of the cluster (Louvain, over a kNN graph of the offline states)
nearest the most uncertain candidate, then explores as `active` does. Its goal policy and
clusters are built once in the offline phase and cached beside the offline learner.

`online-td3` and `online-active` are the paper's zero-dataset ablation (Table OnlineAblation,
appendix "Online Experiments"): no offline data, no offline phase; the learner (td3bc with
`bc_weight` 0, i.e. TD3, without observation standardisation since there are no statistics)
and the model start from their random init, and the buffer holds only collected data. The
candidate initial states of `online-active` still come from the task's rho-hat, which belongs
to the environment, not to the agent's data. The paper updates after every transition: TD3
once, ActiveRL 5 times. Here an epoch of X transitions trains Y = `updates_per_transition` * X
steps; run with protocol `online` (X = 1000), they run while it collects, `updates_per_transition`
* 50 after every 50 steps (`ExperimentConfig.update_every`): the policy is refreshed every 50
steps rather than after each, for a 50th of the paper's loop's Python round trips.

`D+*` is our extension of the start ablation: the start is a uniformly random one of the N
candidates drawn from rho-hat (states of the full dataset), where `A` takes the most uncertain one
and `I` resets from rho. D against A isolates the uncertainty choice; D against I, where the
starts come from (dataset states, moving at the data's speed, against rho's resets at rest).

`*+O` is the paper's "actions from the offline dataset" arm of its action-selection ablation
(uniform `A+R`, dataset `A+O`, uncertainty `A+U`): on every step the offline action at the offline
state nearest the agent's (`collect.dataset_actions`, which says why this reading).

Note: the paper does not say how the ablations terminate; here all twelve keep the uncertainty
threshold of the full method, so only the named component changes. Under `finetune` and
`rnd` the model is only used to log how novel the collected states were.
"""

from __future__ import annotations

import dataclasses

from activerl.collect.config import NO_EARLY_STOP, AgentConfig

METRICS = ("max", "mean", "min", "var")
# td3bc as TD3: no BC term; raw observations, as there are no offline statistics to standardise with.
ONLINE_TD3 = (("bc_weight", 0.0), ("normalize_obs", False))


@dataclasses.dataclass(frozen=True)
class Method:
    name: str
    collects: bool  # False: the offline policy only (evaluated once)
    start: str = "active"
    exploration: str = "uncertainty"
    termination: str = "uncertainty"
    model: str = "representation"  # the uncertainty model the agent scores with
    metric: str | None = None  # overrides the model's metric (the metric ablation)
    # False: start from an empty buffer with the learner and the model at their random init (no
    # offline phase; the online variant). Needs protocol-level offline_steps = model_fit_steps = 0.
    offline_data: bool = True
    # Y = this * X when set (the online variant's updates per collected transition); None: the
    # protocol's Y for the learner.
    updates_per_transition: int | None = None
    # Defaults this preset sets in the learner's config, as (field, value) pairs; explicit learner
    # overrides win. A learner whose config lacks one of the fields is rejected.
    learner_defaults: tuple[tuple[str, object], ...] = ()

    def agent_overrides(self) -> dict:
        """The preset's agent fields, by dotted name (see `AgentConfig.replace`)."""
        out = {"start.rule": self.start, "exploration.rule": self.exploration,
               "termination.rule": self.termination}
        if self.termination == "horizon":
            out.update(NO_EARLY_STOP)  # the baselines have no early stop at all, nor a length cap
        return out


def _build() -> dict[str, Method]:
    methods = {
        "offline": Method("offline", collects=False),
        "finetune": Method("finetune", True, start="rho", exploration="policy", termination="horizon"),
        "rnd": Method("rnd", True, start="rho", exploration="uncertainty", termination="horizon",
                      model="rnd"),
        "active": Method("active", True),
        "restricted": Method("restricted", True, start="reach"),
        "online-td3": Method("online-td3", True, start="rho", exploration="policy", termination="horizon",
                             offline_data=False, updates_per_transition=1, learner_defaults=ONLINE_TD3),
        "online-active": Method("online-active", True, offline_data=False, updates_per_transition=5,
                                learner_defaults=ONLINE_TD3),
    }
    for s_code, start in (("I", "rho"), ("A", "active"), ("D", "random")):
        for p_code, exploration in (("R", "random"), ("P", "policy"), ("U", "uncertainty"), ("O", "dataset")):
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


def make_agent_config(method: Method, family_defaults: dict, **overrides) -> AgentConfig:
    """The agent of `method` on a task family: the family's preset (`experiment.presets`) first, the
    method's preset next, `overrides` (dotted names) last."""
    return AgentConfig().replace(**{**family_defaults, **method.agent_overrides(), **overrides})
