"""The one protocol every offline learner follows, and the registry that names them.

A learner is a module of pure functions over a state pytree (a `flax.struct.PyTreeNode`
whose `config` is a static field, so `update(state, batch, key)` needs nothing else):

    init(key, spec: DataSpec, config) -> state
    update(state, batch: Batch, key) -> (state, metrics)       one gradient step
    train(state, buffer: BufferArrays, n_steps, key) -> (state, metrics)
                                                              n_steps updates in lax.scan
    act(state, obs [B, obs], key=None, deterministic=True) -> actions [B, act]
    sample_actions(state, obs [B, obs], M, key, noise_scale) -> [B, M, act]
                                                              exploration candidates: the
                                                              policy's own samples for
                                                              stochastic actors (noise_scale
                                                              ignored), pi(s) + noise_scale *
                                                              N(0, I) for deterministic ones;
                                                              clipped to the action bounds
    exploration_action(state, obs [B, obs], key) -> [B, act]     the algorithm's usual
                                                              exploration (e.g. TD3 noise)
    begin_finetune(state, total_steps) -> state               start the fine-tuning schedule
                                                              (TD3+BC: the BC weight decays
                                                              smoothly by 5x over total_steps
                                                              updates; BPPO: policy improvement
                                                              starts if BC still runs; others:
                                                              unchanged)
    save(state, path) / load(path) -> state
    offline_view(config, offline_steps) -> config             optional: the config as an offline
                                                              phase of `offline_steps` updates
                                                              reads it, fields it never reads at
                                                              their defaults (the phase's cache
                                                              key; BPPO: its PPO fields when the
                                                              phase is BC alone)

Every function that may be jitted takes the state first; seeds vectorise with `jax.vmap`
over stacked states (the `config` is shared, being static), best through
`training.vmap_seeds`, which shares the seeds' step counter.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any


@dataclasses.dataclass(frozen=True)
class LearnerDef:
    name: str  # registry key, e.g. "td3bc"
    config_cls: type  # frozen dataclass of hyper-parameters, defaults from the original paper
    init: Callable[..., Any]
    update: Callable[..., Any]
    train: Callable[..., Any]
    act: Callable[..., Any]
    sample_actions: Callable[..., Any]
    exploration_action: Callable[..., Any]
    begin_finetune: Callable[..., Any]
    save: Callable[..., Any]
    load: Callable[..., Any]
    stochastic: bool  # True: sample_actions draws from the policy distribution
    offline_view: Callable[[Any, int], Any] | None = None  # see the module docstring


_REGISTRY: dict[str, LearnerDef] = {}


def register(defn: LearnerDef) -> LearnerDef:
    if defn.name in _REGISTRY:
        raise ValueError(f"learner {defn.name!r} registered twice")
    _REGISTRY[defn.name] = defn
    return defn


def get_learner(name: str) -> LearnerDef:
    _load_builtin()
    if name not in _REGISTRY:
        raise ValueError(f"unknown learner {name!r}; known: {', '.join(sorted(_REGISTRY))}")
    return _REGISTRY[name]


def learner_names() -> list[str]:
    _load_builtin()
    return sorted(_REGISTRY)


def _load_builtin() -> None:
    # Importing the package registers the built-in learners.
    import activerl.learners  # noqa: F401
