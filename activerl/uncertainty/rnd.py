"""Random network distillation (Burda et al., 2018, arXiv:1810.12894), the novelty baseline.

A fixed, randomly initialised target network f and a predictor g trained to match it on the
buffer's inputs; novelty(x) = ||g(x) - f(x)||^2, large where g has not been trained.
Two such pairs: one on the standardised state (state novelty) and one on the concatenation
(standardised state, action scaled to [-1, 1]) (pair novelty), trained together on the same
batches. The paper uses RND only as a baseline and gives no details. Note: the original
makes the predictor deeper than the target; here both have the same MLP shape, which is enough
for low-dimensional states.

Note: RND is not an ensemble; its parameters still carry a member axis of size 1 so it shares
the training loop and checkpoint code with the two ensembles.
"""

from __future__ import annotations

import dataclasses
from functools import partial

import jax
import jax.numpy as jnp

from activerl.datasets.replay_buffer import Batch, BufferArrays
from activerl.datasets.scaling import unit_actions
from activerl.datasets.transitions import DataSpec
from activerl.learners.networks import MLP, standardise
from activerl.uncertainty import training
from activerl.uncertainty.networks import apply_per_member, apply_shared, init_ensemble
from activerl.uncertainty.training import UncertaintyState

NAME = "rnd"


@dataclasses.dataclass(frozen=True)
class RNDConfig:
    # --- Model ---
    hidden: tuple[int, ...] = (256, 256)  # hidden widths of target and predictor networks
    out_dim: int = 64  # size of the random features the predictor regresses
    # --- Optimisation ---
    lr: float = 3e-4  # Adam learning rate of the predictors
    batch_size: int = 256  # rows per step
    # share of each batch drawn from the newest data (buffer rows >= recent_start)
    recent_fraction: float = 0.0

    def __post_init__(self):
        training.check_common_config(self)
        if not self.hidden or any(w <= 0 for w in self.hidden) or self.out_dim <= 0:
            raise ValueError(f"Expect positive `hidden` widths and `out_dim`, actually: {self.hidden}, "
                             f"{self.out_dim}")


def _net(config: RNDConfig) -> MLP:
    return MLP(tuple(config.hidden), config.out_dim)


def _pair_inputs(spec: DataSpec, obs: jax.Array, actions: jax.Array) -> jax.Array:
    return jnp.concatenate([standardise(spec, obs), unit_actions(spec, actions)], axis=-1)


def init(key: jax.Array, spec: DataSpec, config: RNDConfig) -> UncertaintyState:
    net = _net(config)
    k_ps, k_pp, k_ts, k_tp = jax.random.split(key, 4)
    x_s = jnp.zeros((1, spec.obs_dim))
    x_p = jnp.zeros((1, spec.obs_dim + spec.act_dim))
    params = {"state": init_ensemble(net, k_ps, 1, x_s), "pair": init_ensemble(net, k_pp, 1, x_p)}
    fixed = {"state": init_ensemble(net, k_ts, 1, x_s), "pair": init_ensemble(net, k_tp, 1, x_p)}
    return training.new_state(config, spec, params, fixed)


def _novelty(net: MLP, predictor, target, x: jax.Array, per_member: bool) -> jax.Array:
    apply = apply_per_member if per_member else apply_shared
    err = apply(net, predictor, x) - jax.lax.stop_gradient(apply(net, target, x))  # [1, N, out]
    return (err ** 2).sum(-1)  # [1, N]


def loss(params, state: UncertaintyState, batch: Batch, key: jax.Array) -> tuple[jax.Array, dict]:
    """Distillation error of both predictors; batch fields are [1, B, ...]."""
    del key
    net, spec = _net(state.config), state.spec
    err_s = _novelty(net, params["state"], state.fixed["state"],
                     standardise(spec, batch.observations), per_member=True).mean(1)  # [1]
    err_p = _novelty(net, params["pair"], state.fixed["pair"],
                     _pair_inputs(spec, batch.observations, batch.actions), per_member=True).mean(1)
    return err_s + err_p, {"state_error": err_s, "pair_error": err_p}


@partial(jax.jit, static_argnames="n_steps")
def fit(state: UncertaintyState, buffer: BufferArrays, n_steps: int, key: jax.Array
        ) -> tuple[UncertaintyState, dict]:
    """`n_steps` Adam steps of both predictors on the same batches."""
    return training.fit_members(state, buffer, n_steps, key, loss, num_members=1)


@jax.jit
def state_uncertainty(state: UncertaintyState, obs: jax.Array) -> jax.Array:
    """obs [B, obs] -> [B]: the state predictor's error."""
    training.check_scoring_inputs(state.spec, obs)
    x = standardise(state.spec, obs)
    return _novelty(_net(state.config), state.params["state"], state.fixed["state"], x, False)[0]


@jax.jit
def pair_uncertainty(state: UncertaintyState, obs: jax.Array, actions: jax.Array) -> jax.Array:
    """obs [B, obs], actions [B, M, act] -> [B, M]: the pair predictor's error."""
    training.check_scoring_inputs(state.spec, obs, actions)
    b, m, _ = actions.shape
    x = _pair_inputs(state.spec, jnp.repeat(obs, m, axis=0), actions.reshape(b * m, -1))  # [B*M, in]
    err = _novelty(_net(state.config), state.params["pair"], state.fixed["pair"], x, False)  # [1, B*M]
    return err[0].reshape(b, m)


DEFINITION = training.define(NAME, RNDConfig, init, fit, state_uncertainty, pair_uncertainty)
