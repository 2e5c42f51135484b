"""The reference code's uncertainty model: an ensemble of dynamics MLPs predicting s' - s.

Source: the paper's public reference code (see shared/notes/reference-implementation.md): 5 MLPs,
hidden 256, Adam 3e-4, batch 256, MSE on the state delta, uncertainty = the largest pairwise
distance between the members' predictions.

Note: the reference feeds raw states and predicts the raw delta; here inputs are standardised
with the offline statistics and the target is the delta in standardised units,
(s' - s) / obs_std, so no state dimension dominates the loss by its scale alone.
Note: the reference trains one randomly chosen member per step; `one_member_per_step=True`
does that, the default trains every member each step on its own batch.
Note: the reference scores with the L2 distance, max_ij ||p_i - p_j||; here the shared
`disagreement` metrics use the squared distance. For "max" the ranking is the same (sqrt is
monotone); for "mean" it is not.
Note: the model is of (s, a) -> s', so the uncertainty of a state alone is defined here as the
disagreement of the predictions at the centre of the action box (a = 0 for [-1, 1]^n): the
"do nothing" step from s, which needs no policy and is in the data's action range.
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
from activerl.uncertainty.networks import apply_per_member, apply_shared, center_action, init_ensemble
from activerl.uncertainty.training import UncertaintyState

NAME = "dynamics"


@dataclasses.dataclass(frozen=True)
class DynamicsConfig:
    # --- Model ---
    # hidden layer widths of each member (reference: 256; 512 with IQL)
    hidden: tuple[int, ...] = (256, 256)
    num_members: int = 5  # ensemble size K (reference: 5)
    # --- Optimisation ---
    lr: float = 3e-4  # Adam learning rate (reference: 3e-4)
    batch_size: int = 256  # rows per member per step (reference: 256)
    # share of each batch drawn from the newest data (buffer rows >= recent_start)
    recent_fraction: float = 0.0
    # train only one random member per step, as the reference does
    one_member_per_step: bool = False
    # --- Scoring ---
    # disagreement metric over the members' predicted deltas: "max", "mean", "min", "var"
    metric: str = "max"

    def __post_init__(self):
        training.check_ensemble_config(self)
        if not self.hidden or any(w <= 0 for w in self.hidden):
            raise ValueError(f"Expect `hidden` to be positive widths, actually: {self.hidden}")


def _model(config: DynamicsConfig, spec: DataSpec) -> MLP:
    return MLP(tuple(config.hidden), spec.obs_dim)


def _inputs(spec: DataSpec, obs: jax.Array, actions: jax.Array) -> jax.Array:
    return jnp.concatenate([standardise(spec, obs), unit_actions(spec, actions)], axis=-1)


def init(key: jax.Array, spec: DataSpec, config: DynamicsConfig) -> UncertaintyState:
    example = jnp.zeros((1, spec.obs_dim + spec.act_dim))
    params = init_ensemble(_model(config, spec), key, config.num_members, example)
    return training.new_state(config, spec, params)


def loss(params, state: UncertaintyState, batch: Batch, key: jax.Array) -> tuple[jax.Array, dict]:
    """MSE of the predicted standardised delta per member; batch fields are [K, B, ...]."""
    del key
    spec = state.spec
    target = (batch.next_observations - batch.observations) / jnp.asarray(spec.obs_std)  # [K, B, obs]
    pred = apply_per_member(_model(state.config, spec), params,
                            _inputs(spec, batch.observations, batch.actions))  # [K, B, obs]
    mse = ((pred - target) ** 2).mean((1, 2))  # [K]
    return mse, {}


@partial(jax.jit, static_argnames="n_steps")
def fit(state: UncertaintyState, buffer: BufferArrays, n_steps: int, key: jax.Array
        ) -> tuple[UncertaintyState, dict]:
    """`n_steps` Adam steps (all members, or one random member with `one_member_per_step`)."""
    cfg = state.config
    return training.fit_members(state, buffer, n_steps, key, loss, cfg.num_members,
                                one_member_per_step=cfg.one_member_per_step)


def predict_delta(state: UncertaintyState, obs: jax.Array, actions: jax.Array) -> jax.Array:
    """obs [N, obs], actions [N, act] -> predicted standardised deltas [K, N, obs]."""
    return apply_shared(_model(state.config, state.spec), state.params, _inputs(state.spec, obs, actions))


@jax.jit
def state_uncertainty(state: UncertaintyState, obs: jax.Array) -> jax.Array:
    """obs [B, obs] -> [B]: disagreement of the predicted step under the centre action."""
    training.check_scoring_inputs(state.spec, obs)
    actions = jnp.broadcast_to(center_action(state.spec), (obs.shape[0], state.spec.act_dim))
    return disagreement(predict_delta(state, obs, actions), state.config.metric)


@jax.jit
def pair_uncertainty(state: UncertaintyState, obs: jax.Array, actions: jax.Array) -> jax.Array:
    """obs [B, obs], actions [B, M, act] -> [B, M]: disagreement of the predicted steps."""
    training.check_scoring_inputs(state.spec, obs, actions)
    b, m, _ = actions.shape
    obs_rep = jnp.repeat(obs, m, axis=0)  # [B*M, obs], row-major like actions.reshape
    pred = predict_delta(state, obs_rep, actions.reshape(b * m, -1))  # [K, B*M, obs]
    return disagreement(pred, state.config.metric).reshape(b, m)


DEFINITION = training.define(NAME, DynamicsConfig, init, fit, state_uncertainty, pair_uncertainty)
