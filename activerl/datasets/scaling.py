"""Standardised observations and unit actions: each conversion written once, for every layer.

The learners, the uncertainty models, the shipped behaviour policies and the start clusters all
call these. Each works on NumPy arrays (with NumPy) and on JAX arrays, traced ones included
(with jax.numpy, imported only then, so NumPy-only data generation never loads JAX).

| function         | maps                                       | statistics / bounds from           |
|------------------|--------------------------------------------|------------------------------------|
| `fit_statistics` | observations [N, obs] -> (mean, std + eps) | the offline data, fitted once      |
| `standardise`    | x -> (x - mean) / std, in x's dtype        | `fit_statistics`, never refitted   |
| `unit_actions`   | [low, high] -> [-1, 1]                     | `DataSpec.action_low/high`         |
| `env_actions`    | [-1, 1] -> [low, high], clipped            | `DataSpec.action_low/high`         |
"""

from __future__ import annotations

import numpy as np

# Added to the fitted std, so a constant coordinate does not divide by zero.
STD_EPS = 1e-3
# Smallest action range `unit_actions` divides by (a degenerate box [a, a] maps to -1, not inf).
RANGE_EPS = 1e-6


def _array_module(x):
    """NumPy for NumPy arrays, jax.numpy for anything else (JAX arrays and tracers)."""
    if isinstance(x, np.ndarray | np.generic):
        return np
    import jax.numpy as jnp

    return jnp


def fit_statistics(x: np.ndarray, eps: float = STD_EPS) -> tuple[np.ndarray, np.ndarray]:
    """(mean, std + eps) over the rows of x [N, dim], in x's dtype."""
    return x.mean(0), x.std(0) + eps


def standardise(x, mean, std):
    """(x - mean) / std with the statistics cast to x's dtype."""
    xp = _array_module(x)
    return (x - xp.asarray(mean, x.dtype)) / xp.asarray(std, x.dtype)


def unit_actions(spec, actions):
    """Environment actions in [low, high] -> unit actions in [-1, 1] (`spec`: a `DataSpec`)."""
    xp = _array_module(actions)
    low = xp.asarray(spec.action_low, actions.dtype)
    high = xp.asarray(spec.action_high, actions.dtype)
    return 2.0 * (actions - low) / xp.maximum(high - low, RANGE_EPS) - 1.0


def env_actions(spec, unit):
    """Unit actions in [-1, 1] -> environment actions, clipped to [low, high] (`spec`: a `DataSpec`).

    Note: the bounds are in the array module's default float (float32 in JAX, float64 in NumPy,
    the result then float64), as the learners and the behaviour policies have always computed it."""
    xp = _array_module(unit)
    low, high = xp.asarray(spec.action_low), xp.asarray(spec.action_high)
    return xp.clip(low + (unit + 1.0) * 0.5 * (high - low), low, high)
