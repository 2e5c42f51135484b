"""Behaviour cloning: regress the dataset's actions, deterministically or by Gaussian likelihood.

The baseline of the TD3+BC, IQL and CQL papers and of this project's paper (which used d3rlpy's
BC, batch 1024, 30k steps, on legged locomotion and as a maze baseline).

    deterministic (default): (pi(s) - a)^2,  pi(s) = tanh(MLP(s))
    stochastic:              -log N(a; tanh(mu(s)), sigma),  sigma state-independent

The default is deterministic (d3rlpy's `BCConfig` default policy is deterministic, and
`LearnerDef.stochastic` is False for "bc"); with `stochastic=True`, `sample_actions`
draws from the Gaussian and ignores `noise_scale`. One `update` is one actor step.
BC learns the same thing offline and online, so `begin_finetune` changes nothing.
"""

from __future__ import annotations

import dataclasses
import functools

import flax.struct
import jax
import jax.numpy as jnp
import optax

from activerl.datasets.replay_buffer import Batch
from activerl.datasets.transitions import DataSpec
from activerl.learners import checkpoint
from activerl.learners.acting import make_acting
from activerl.learners.networks import (
    DeterministicActor,
    GaussianActor,
    PolicyOutput,
    check_network_init,
    prepare_batch,
    standardise,
)
from activerl.learners.protocol import LearnerDef, register
from activerl.learners.training import adam_step, check_config, make_train, unchanged_by_finetune


@dataclasses.dataclass(frozen=True)
class BCConfig:
    # --- BC ---
    # Gaussian policy trained by likelihood (True) or deterministic by squared error (False)
    stochastic: bool = False
    # bounds of the Gaussian policy's log-std (stochastic only)
    log_std_min: float = -5.0
    log_std_max: float = 2.0
    # std of the Gaussian exploration noise online (deterministic only), unit action space
    exploration_noise: float = 0.1
    # d3rlpy's BC learning rate, and the batch size the paper used with it
    lr: float = 1e-3
    batch_size: int = 1024
    # --- Networks and data ---
    hidden_dims: tuple[int, ...] = (256, 256)
    # standardise observations with the offline statistics
    normalize_obs: bool = True
    # initial weights (networks.NETWORK_INITS): "flax" (lecun-normal, zero biases) or "pytorch"
    # (uniform +-1/sqrt(fan_in), as d3rlpy and the reference codes' torch ports; issue 45)
    network_init: str = "flax"

    def __post_init__(self):
        check_config(self, positive=("lr", "batch_size"))
        check_network_init(self)
        if self.exploration_noise < 0:
            raise ValueError(f"Expect `BCConfig.exploration_noise` >= 0, actually: {self.exploration_noise}")


class BCState(flax.struct.PyTreeNode):
    actor: dict
    actor_opt: optax.OptState
    step: jax.Array  # int32: updates done so far
    config: BCConfig = flax.struct.field(pytree_node=False)
    spec: DataSpec = flax.struct.field(pytree_node=False)


def _actor(config: BCConfig, spec: DataSpec):
    if config.stochastic:
        return GaussianActor(config.hidden_dims, spec.act_dim, config.log_std_min, config.log_std_max,
                             config.network_init)
    return DeterministicActor(config.hidden_dims, spec.act_dim, config.network_init)


@functools.partial(jax.jit, static_argnames=("spec", "config"))
def init(key: jax.Array, spec: DataSpec, config: BCConfig = BCConfig()) -> BCState:
    """A fresh state. Seeds: `jax.vmap(functools.partial(init, spec=spec, config=cfg))(keys)`."""
    actor = _actor(config, spec).init(key, jnp.zeros((1, spec.obs_dim)))
    return BCState(actor=actor, actor_opt=optax.adam(config.lr).init(actor),
                   step=jnp.zeros((), jnp.int32), config=config, spec=spec)


def actor_loss(params, state: BCState, batch: Batch) -> tuple[jax.Array, dict]:
    out = _actor(state.config, state.spec).apply(params, batch.observations)
    mse = ((out.mode() - batch.actions) ** 2).mean()
    if state.config.stochastic:
        loss = -out.log_prob(batch.actions).mean()
        return loss, {"actor/loss": loss, "actor/mse": mse}
    return mse, {"actor/loss": mse, "actor/mse": mse}


@jax.jit
def update(state: BCState, batch: Batch, key: jax.Array) -> tuple[BCState, dict]:
    """One actor step (`key` is unused: the loss is deterministic given the batch)."""
    del key
    batch = prepare_batch(state.spec, batch, state.config.normalize_obs)
    (_, info), grads = jax.value_and_grad(actor_loss, has_aux=True)(state.actor, state, batch)
    actor, actor_opt = adam_step(optax.adam(state.config.lr), state.actor, state.actor_opt, grads)
    return state.replace(actor=actor, actor_opt=actor_opt, step=state.step + 1), info


def policy(state: BCState, obs: jax.Array) -> PolicyOutput:
    return _actor(state.config, state.spec).apply(
        state.actor, standardise(state.spec, obs, state.config.normalize_obs))


train = make_train(update)
act, sample_actions, exploration_action = make_acting(policy)

DEFINITION = register(LearnerDef(
    name="bc", config_cls=BCConfig, init=init, update=update, train=train, act=act,
    sample_actions=sample_actions, exploration_action=exploration_action,
    begin_finetune=unchanged_by_finetune, save=checkpoint.save, load=checkpoint.load, stochastic=False,
))
