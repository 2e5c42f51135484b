"""The paper's uncertainty model: an ensemble of contrastive representation models.

Paper: "Active Reinforcement Learning Strategies for Offline Policy Improvement", Section
"Representation-based Uncertainty Estimation" and Appendix "Uncertainty Model". The reference
code has no such model (it uses a dynamics ensemble, see `dynamics.py`).

A member is E = (E^s, E^a), each two affine layers with a ReLU between: E(s) = E^s(s) and
E(s, a) = E^s(s) + E^a(a). It maximises, per transition (s, a, s'),

    L = log sigma(v . v+) + log(1 - sigma(v . v-)) - lam * ||v_hat+ - v+||^2,
    v = E^s(s), v+ = E^s(s'), v- = E^s(s''), v_hat+ = E(s, a).

K members, no weight sharing, each with its own initialisation and minibatches. The uncertainty
of a state (or pair) is the disagreement of the K embeddings (`metrics.disagreement`).

Note: the negative s'' is the anchor state of another row of the member's own batch
(`roll(v, 1)`): rows are drawn independently and uniformly, so it is a state sampled from the
data, and its embedding is already computed. Note: log(1 - sigma(x)) = log_sigmoid(-x), which
stays finite for any logit. Note: observations are standardised with the offline statistics;
actions are mapped from their bounds to [-1, 1].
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
from activerl.uncertainty.metrics import disagreement
from activerl.uncertainty.networks import apply_per_member, apply_shared, init_ensemble
from activerl.uncertainty.training import UncertaintyState

NAME = "representation"


@dataclasses.dataclass(frozen=True)
class RepresentationConfig:
    # --- Model ---
    # width of each encoder's hidden layer (paper: 256; 512 for antmaze and Go1)
    hidden: int = 256
    # embedding size. 64 is ample for states of 2-30 dims and keeps scoring 256 actions per
    # state cheap; the paper does not state it
    embed_dim: int = 64
    # ensemble size K (paper: 5)
    num_members: int = 5
    # weight of the transition term ||E(s, a) - E^s(s')||^2 (paper: 1.0)
    lam: float = 1.0
    # --- Optimisation ---
    lr: float = 3e-4  # Adam learning rate
    batch_size: int = 256  # rows per member per step
    # share of each batch drawn from the newest data (buffer rows >= recent_start)
    recent_fraction: float = 0.0
    # --- Scoring ---
    # disagreement metric: "max" (paper), "mean", "min", "var"
    metric: str = "max"

    def __post_init__(self):
        training.check_ensemble_config(self)
        if self.hidden <= 0 or self.embed_dim <= 0:
            raise ValueError(f"Expect positive `hidden` and `embed_dim`, actually: {self.hidden}, "
                             f"{self.embed_dim}")
        if self.lam < 0:
            raise ValueError(f"Expect `lam` >= 0, actually: {self.lam}")


def _encoders(config: RepresentationConfig) -> tuple[MLP, MLP]:
    return MLP((config.hidden,), config.embed_dim), MLP((config.hidden,), config.embed_dim)


def init(key: jax.Array, spec: DataSpec, config: RepresentationConfig) -> UncertaintyState:
    state_enc, action_enc = _encoders(config)
    key_s, key_a = jax.random.split(key)
    params = {
        "state": init_ensemble(state_enc, key_s, config.num_members, jnp.zeros((1, spec.obs_dim))),
        "action": init_ensemble(action_enc, key_a, config.num_members, jnp.zeros((1, spec.act_dim))),
    }
    return training.new_state(config, spec, params)


def loss(params, state: UncertaintyState, batch: Batch, key: jax.Array) -> tuple[jax.Array, dict]:
    """Negated paper objective per member; batch fields are [K, B, ...]."""
    del key
    state_enc, action_enc = _encoders(state.config)
    spec = state.spec
    v = apply_per_member(state_enc, params["state"], standardise(spec, batch.observations))  # [K, B, D]
    v_pos = apply_per_member(state_enc, params["state"], standardise(spec, batch.next_observations))
    v_neg = jnp.roll(v, 1, axis=1)  # [K, B, D]: another row's anchor state
    v_hat = v + apply_per_member(action_enc, params["action"], unit_actions(spec, batch.actions))
    logit_pos = (v * v_pos).sum(-1)  # [K, B]
    logit_neg = (v * v_neg).sum(-1)
    contrastive = jax.nn.log_sigmoid(logit_pos) + jax.nn.log_sigmoid(-logit_neg)
    transition = ((v_hat - v_pos) ** 2).sum(-1)  # [K, B]
    objective = contrastive - state.config.lam * transition
    info = {"contrastive": -contrastive.mean(1), "transition_mse": transition.mean(1)}
    return -objective.mean(1), info


@partial(jax.jit, static_argnames="n_steps")
def fit(state: UncertaintyState, buffer: BufferArrays, n_steps: int, key: jax.Array
        ) -> tuple[UncertaintyState, dict]:
    """`n_steps` Adam steps of every member on its own batches (see `training.fit_members`)."""
    return training.fit_members(state, buffer, n_steps, key, loss, state.config.num_members)


def state_embeddings(state: UncertaintyState, obs: jax.Array) -> jax.Array:
    """obs [B, obs] -> E^s_k(s), [K, B, D]."""
    state_enc, _ = _encoders(state.config)
    return apply_shared(state_enc, state.params["state"], standardise(state.spec, obs))


def pair_embeddings(state: UncertaintyState, obs: jax.Array, actions: jax.Array) -> jax.Array:
    """obs [B, obs], actions [B, M, act] -> E_k(s, a), [K, B, M, D]; E^s runs once per state."""
    _, action_enc = _encoders(state.config)
    v_s = state_embeddings(state, obs)  # [K, B, D]
    v_a = apply_shared(action_enc, state.params["action"], unit_actions(state.spec, actions))  # [K, B, M, D]
    return v_s[:, :, None, :] + v_a


@jax.jit
def state_uncertainty(state: UncertaintyState, obs: jax.Array) -> jax.Array:
    """obs [B, obs] -> [B]: disagreement of the K state embeddings."""
    training.check_scoring_inputs(state.spec, obs)
    return disagreement(state_embeddings(state, obs), state.config.metric)


@jax.jit
def pair_uncertainty(state: UncertaintyState, obs: jax.Array, actions: jax.Array) -> jax.Array:
    """obs [B, obs], actions [B, M, act] -> [B, M]: disagreement of the K embeddings E(s, a)."""
    training.check_scoring_inputs(state.spec, obs, actions)
    z = pair_embeddings(state, obs, actions)  # [K, B, M, D]
    k, b, m, d = z.shape
    return disagreement(z.reshape(k, b * m, d), state.config.metric).reshape(b, m)


DEFINITION = training.define(NAME, RepresentationConfig, init, fit, state_uncertainty, pair_uncertainty)
