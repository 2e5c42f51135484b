"""The one interface every uncertainty model follows, and the registry that names them.

    init(key, spec: DataSpec, config) -> state
    fit(state, buffer: BufferArrays, n_steps, key) -> (state, metrics)   lax.scan training;
                                          call again on a grown buffer to refit
    state_uncertainty(state, obs [B, obs]) -> [B]
    pair_uncertainty(state, obs [B, obs], actions [B, M, act]) -> [B, M]
    save(state, path) / load(path) -> state

The scoring functions are jitted and batched. Higher means less known.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any


@dataclasses.dataclass(frozen=True)
class UncertaintyDef:
    name: str  # registry key: "representation", "dynamics", "rnd"
    config_cls: type
    init: Callable[..., Any]
    fit: Callable[..., Any]
    state_uncertainty: Callable[..., Any]
    pair_uncertainty: Callable[..., Any]
    save: Callable[..., Any]
    load: Callable[..., Any]


_REGISTRY: dict[str, UncertaintyDef] = {}


def register(defn: UncertaintyDef) -> UncertaintyDef:
    if defn.name in _REGISTRY:
        raise ValueError(f"uncertainty model {defn.name!r} registered twice")
    _REGISTRY[defn.name] = defn
    return defn


def get_uncertainty_model(name: str) -> UncertaintyDef:
    import activerl.uncertainty  # noqa: F401  (registers the built-ins)

    if name not in _REGISTRY:
        raise ValueError(
            f"unknown uncertainty model {name!r}; known: {', '.join(sorted(_REGISTRY))}"
        )
    return _REGISTRY[name]
