"""The paper's settings per task family, the first layer of every run's config.

A run's config is built in three layers: the family's preset (this module: which learner, the
agent's epsilon and beta, the ensemble's width, X, Y and the epochs the paper gives for the
family), then the method's preset (`experiment.methods`: start, exploration, termination), then
the user's overrides. The compute protocol (`experiment.protocols`) scales the offline phase, the
model fits and the evaluation, and may cut Y for this CPU. A new family plugs in by adding its
`FamilyPreset` to `FAMILY_PRESETS`.
"""

from __future__ import annotations

import dataclasses
import types

from activerl.checks import at_least, in_closed, non_negative


@dataclasses.dataclass(frozen=True)
class FamilyPreset:
    family: str  # the tasks' `family` attribute
    learner: str  # the paper's offline and fine-tuning learner for the family
    # epsilon and beta (noise) of the exploration for a deterministic actor (appendix)
    epsilon: float
    noise_scale: float
    # epochs E by task-name prefix (the longest matching prefix wins; "" = any task of the family)
    epochs: types.MappingProxyType
    # width of the representation ensemble's hidden layers (appendix: 256; 512 antmaze and Go1)
    model_hidden: int = 256
    # X: environment steps collected per epoch (appendix: 5,000 for every family)
    steps_per_epoch: int = 5000
    # Y: learner updates after each epoch's collection, per learner (appendix: 25k TD3+BC, 50k IQL)
    learner_steps_per_epoch: types.MappingProxyType = dataclasses.field(
        default_factory=lambda: types.MappingProxyType({"td3bc": 25_000, "iql": 50_000, "cql": 25_000,
                                                        "bc": 25_000, "bppo": 25_000}))
    # epsilon and beta for a stochastic actor (IQL): "no noise, the policy's own samples" (appendix)
    stochastic_epsilon: float = 0.3
    stochastic_noise_scale: float = 0.0
    # fields of the family's learner config that differ from the learner's defaults (applied when a
    # run uses the family's learner; a method's and the user's overrides come on top)
    learner_config: types.MappingProxyType = dataclasses.field(
        default_factory=lambda: types.MappingProxyType({}))

    def __post_init__(self):
        in_closed(self, "epsilon", 0.0, 1.0)
        in_closed(self, "stochastic_epsilon", 0.0, 1.0)
        non_negative(self, "noise_scale", "stochastic_noise_scale")
        at_least(self, "model_hidden", 1)
        at_least(self, "steps_per_epoch", 1)

    def epochs_for(self, task_name: str) -> int:
        matches = [p for p in self.epochs if task_name.startswith(p)]
        if not matches:
            raise ValueError(f"family {self.family!r} has no epoch count for task {task_name!r}; "
                             f"prefixes: {', '.join(self.epochs)}")
        return self.epochs[max(matches, key=len)]

    def agent_defaults(self, stochastic_actor: bool) -> dict:
        """The agent fields this preset sets, by dotted name (see `AgentConfig.replace`)."""
        if stochastic_actor:
            return {"exploration.epsilon": self.stochastic_epsilon,
                    "exploration.noise_scale": self.stochastic_noise_scale}
        return {"exploration.epsilon": self.epsilon, "exploration.noise_scale": self.noise_scale}


FAMILY_PRESETS = {
    p.family: p for p in (
        FamilyPreset("maze2d", learner="td3bc", epsilon=0.5, noise_scale=0.3,
                     epochs=types.MappingProxyType({"maze2d-umaze": 8, "maze2d-medium": 8,
                                                    "maze2d-large": 16})),
        FamilyPreset("locomotion", learner="td3bc", epsilon=0.25, noise_scale=0.1,
                     epochs=types.MappingProxyType({"": 10})),
        # The paper's CARLA roundabout, with IQL at its sparse-reward (antmaze) settings, not the
        # paper's CQL: on this data CQL's Q falls without bound (ours and d3rlpy's alike) and its
        # policy takes the east exit in 0-25% of episodes; IQL takes it in 100% (issue 47,
        # docs/findings.md#roundabout-learner). No reward shift: a crash ends the episode too, so a
        # per-step penalty would reward crashing. 128-wide networks for the 42-dim observation.
        # Epochs: not given (8, as antmaze's). IQL's actor is stochastic, so exploration uses
        # `stochastic_epsilon` and the policy's own samples.
        FamilyPreset("roundabout", learner="iql", epsilon=0.5, noise_scale=0.3,
                     epochs=types.MappingProxyType({"": 8}),
                     learner_config=types.MappingProxyType({"expectile": 0.9, "temperature": 10.0,
                                                            "hidden_dims": (128, 128)})),
        # The paper's antmaze: IQL with its antmaze settings (expectile 0.9, temperature 10, reward
        # r - 1), epsilon 0.3 and beta 0 whatever the actor, the ensemble 512 wide (appendix).
        FamilyPreset("antmaze", learner="iql", epsilon=0.3, noise_scale=0.0,
                     epochs=types.MappingProxyType({"": 8}), model_hidden=512,
                     learner_config=types.MappingProxyType({"expectile": 0.9, "temperature": 10.0,
                                                            "reward_shift": -1.0})),
        # The paper's Go1: BC offline, BPPO in the active phase (section 4), which is one learner
        # here: `bppo` clones the data until `begin_finetune`, then improves by clipped steps. Its
        # actor is stochastic (epsilon 0.3, its own samples); epochs not given (8); ensemble 512.
        # BPPO in rounds of 1,000 steps, pi_old replaced and the clip's decay restarted at each
        # (the reference code's one run of ~1,000 steps, again on the grown buffer): with pi_old
        # replaced every 10 steps and the clip decayed once, the cloned gait fell apart on the
        # flat data alone within 5,000 steps (benchmarks/go1_bppo_probe.py, docs/findings.md#go1-bppo).
        FamilyPreset("go1", learner="bppo", epsilon=0.3, noise_scale=0.0,
                     epochs=types.MappingProxyType({"": 8}), model_hidden=512,
                     learner_config=types.MappingProxyType({"k_steps": 1000, "restart_decay": True})),
    )
}


def get_family_preset(family: str) -> FamilyPreset:
    if family not in FAMILY_PRESETS:
        raise ValueError(f"no preset for task family {family!r}; known: {', '.join(FAMILY_PRESETS)}")
    return FAMILY_PRESETS[family]
