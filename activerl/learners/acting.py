"""From a learner's policy head to actions: `act`, `sample_actions`, `exploration_action`.

A learner provides `policy(state, obs) -> PolicyOutput` on *raw* observations (it standardises
them itself) in unit action space; `make_acting(policy)` returns the three protocol functions,
jitted, which map back to the task's action bounds and clip there.

- `act(state, obs, key=None, deterministic=True)`: the policy's mode; with
  `deterministic=False`, the learner's online behaviour (a policy sample, or for deterministic
  actors pi(s) + `config.exploration_noise` * N(0, I)), which needs `key`.
- `sample_actions(state, obs, M, key, noise_scale)`: [B, M, A] exploration candidates, the
  policy's own samples for stochastic actors (`noise_scale` ignored, as the paper does for
  IQL), pi(s) + noise_scale * N(0, I) in unit space for deterministic ones (the paper's beta).
- `exploration_action(state, obs, key)`: `act(..., deterministic=False)`.
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import jax
import jax.numpy as jnp

from activerl.datasets.scaling import env_actions
from activerl.learners.networks import PolicyOutput


def _check_obs(state, obs) -> None:
    if obs.ndim != 2 or obs.shape[1] != state.spec.obs_dim:
        raise ValueError(
            f"Expect observations of shape [B, {state.spec.obs_dim}], actually: {tuple(obs.shape)}"
        )


def _noisy(out: PolicyOutput, key: jax.Array, scale: float, shape: tuple[int, ...]) -> jax.Array:
    """Unit actions: policy samples if stochastic, else mode + scale * N(0, I), clipped."""
    if out.log_std is not None:
        return out.sample(key, shape)
    noise = scale * jax.random.normal(key, shape + out.mean.shape)
    return jnp.clip(out.mean + noise, -1.0, 1.0)


def make_acting(policy: Callable[..., PolicyOutput]) -> tuple[Callable, Callable, Callable]:
    @functools.partial(jax.jit, static_argnames="deterministic")
    def act(state, obs: jax.Array, key: jax.Array | None = None, deterministic: bool = True) -> jax.Array:
        """Actions [B, A] within the action bounds for raw observations [B, obs]."""
        _check_obs(state, obs)
        out = policy(state, obs)
        if deterministic:
            return env_actions(state.spec, out.mode())
        if key is None:
            raise ValueError("act(..., deterministic=False) needs a `key`")
        # Only deterministic actors have (and need) an `exploration_noise` field.
        scale = state.config.exploration_noise if out.log_std is None else 0.0
        return env_actions(state.spec, _noisy(out, key, scale, ()))

    @functools.partial(jax.jit, static_argnames="M")
    def sample_actions(state, obs: jax.Array, M: int, key: jax.Array, noise_scale: float) -> jax.Array:
        """M candidate actions per observation: [B, M, A], within the action bounds."""
        _check_obs(state, obs)
        if not isinstance(M, int) or M <= 0:
            raise ValueError(f"Expect `M` to be a positive int, actually: {M!r}")
        unit = _noisy(policy(state, obs), key, noise_scale, (M,))  # [M, B, A]
        return env_actions(state.spec, jnp.swapaxes(unit, 0, 1))  # [B, M, A]

    def exploration_action(state, obs: jax.Array, key: jax.Array) -> jax.Array:
        """The learner's usual online exploration action: [B, A]."""
        return act(state, obs, key, deterministic=False)

    return act, sample_actions, exploration_action
