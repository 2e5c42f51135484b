"""The networks the uncertainty models are built from, and how an ensemble of them is held.

An ensemble is one flax module whose parameters carry a leading member axis [K, ...]
(RLPD `Ensemble`, OGBench `ensemblize`), initialised and applied with `jax.vmap` over that
axis: `apply_shared` feeds every member the same inputs (scoring), `apply_per_member` gives
member k its own inputs [K, ...] (each member trains on its own minibatches).
"""

from __future__ import annotations

from collections.abc import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp

from activerl.datasets.transitions import DataSpec


class MLP(nn.Module):
    """Affine layers with ReLU between them; no activation on the output."""

    hidden: Sequence[int]  # widths of the hidden layers; (256,) = two affine layers
    out_dim: int

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        for width in self.hidden:
            x = nn.relu(nn.Dense(width)(x))
        return nn.Dense(self.out_dim)(x)


def init_ensemble(module: nn.Module, key: jax.Array, num_members: int, *example_inputs) -> dict:
    """Independent initialisations, one per member: every leaf gets a leading axis [K, ...]."""
    keys = jax.random.split(key, num_members)
    return jax.vmap(lambda k: module.init(k, *example_inputs))(keys)


def apply_shared(module: nn.Module, params: dict, *inputs) -> jax.Array:
    """Every member on the same inputs: [B, ...] -> [K, B, ...]."""
    return jax.vmap(lambda p: module.apply(p, *inputs))(params)


def apply_per_member(module: nn.Module, params: dict, *inputs) -> jax.Array:
    """Member k on inputs[k]: [K, B, ...] -> [K, B, ...]."""
    return jax.vmap(module.apply)(params, *inputs)


def standardize_obs(spec: DataSpec, obs: jax.Array) -> jax.Array:
    """With the offline dataset's statistics, fitted once (a grown buffer does not move them)."""
    return (obs - jnp.asarray(spec.obs_mean, obs.dtype)) / jnp.asarray(spec.obs_std, obs.dtype)


def scale_actions(spec: DataSpec, actions: jax.Array) -> jax.Array:
    """Actions are bounded, so they are mapped from [low, high] to [-1, 1] rather than standardised."""
    low = jnp.asarray(spec.action_low, actions.dtype)
    high = jnp.asarray(spec.action_high, actions.dtype)
    return 2.0 * (actions - low) / jnp.maximum(high - low, 1e-6) - 1.0


def center_action(spec: DataSpec) -> jax.Array:
    """The middle of the action box, [act_dim] (zero for [-1, 1]^n)."""
    return 0.5 * (jnp.asarray(spec.action_low, jnp.float32) + jnp.asarray(spec.action_high, jnp.float32))
