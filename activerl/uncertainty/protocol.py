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

import numpy as np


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


def score_in_chunks(score: Callable[[Any, Any], Any], state, observations: np.ndarray, chunk: int,
                    pad: bool = False) -> np.ndarray:
    """score(state, obs [B, obs_dim]) -> [B], applied to observations [N, obs_dim] `chunk` rows at
    a time (bounded memory) -> float32 [N]. `pad` zero-pads the last chunk to `chunk` rows, so every
    call has one shape and compiles once, whatever N (worth it for many different N; the agent's
    per-step single states stay unpadded)."""
    if chunk <= 0:
        raise ValueError(f"Expect a positive `chunk`, actually: {chunk}")
    obs = np.asarray(observations, np.float32)
    n = len(obs)
    if pad and n % chunk:
        obs = np.concatenate([obs, np.zeros((chunk - n % chunk,) + obs.shape[1:], np.float32)])
    out = [np.asarray(score(state, obs[i:i + chunk]), np.float32) for i in range(0, len(obs), chunk)]
    return np.concatenate(out)[:n] if out else np.zeros(0, np.float32)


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
