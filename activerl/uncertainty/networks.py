"""How an ensemble of an uncertainty model's networks is held. The networks are the learners' `MLP`
(`activerl.learners.networks`); their inputs are standardised and scaled by `activerl.datasets.scaling`.

An ensemble is one flax module whose parameters carry a leading member axis [K, ...]
(RLPD `Ensemble`, OGBench `ensemblize`), initialised and applied with `jax.vmap` over that
axis: `apply_shared` feeds every member the same inputs (scoring), `apply_per_member` gives
member k its own inputs [K, ...] (each member trains on its own minibatches).
"""

from __future__ import annotations

import flax.linen as nn
import jax
import jax.numpy as jnp

from activerl.datasets.transitions import DataSpec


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


def center_action(spec: DataSpec) -> jax.Array:
    """The middle of the action box, [act_dim] (zero for [-1, 1]^n)."""
    return 0.5 * (jnp.asarray(spec.action_low, jnp.float32) + jnp.asarray(spec.action_high, jnp.float32))
