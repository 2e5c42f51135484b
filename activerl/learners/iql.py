"""IQL: implicit Q-learning, an upper-expectile value function and advantage-weighted BC.

Paper: Kostrikov, Nair & Levine, "Offline Reinforcement Learning with Implicit Q-Learning",
ICLR 2022, https://arxiv.org/abs/2110.06169. Reference code: https://github.com/ikostrikov/implicit_q_learning.

    value:  L2^tau(min_i Q_targ_i(s, a) - V(s)),   L2^tau(u) = |tau - 1(u < 0)| u^2
    critic: (r + gamma (1 - d) V(s') - Q_i(s, a))^2 for both critics
    actor:  -min(exp(temperature * (min_i Q_targ_i(s, a) - V(s))), max_weight) log pi(a | s)

IQL fine-tunes online with this same update (the IQL paper), so `begin_finetune` changes
nothing. One `update` is one value, one actor and one critic step, in the reference code's order
(the actor and the critic use the freshly updated V), then one soft target update. With
`q_target_after_value_step=False` the critic's target uses V before this step (d3rlpy 2.8, whose
one optimiser steps Q and V together); with `log_std_sigmoid` the log-std is d3rlpy's
min + sigmoid(p) (max - min). With both (and `network_init="pytorch"`) an update equals d3rlpy's
IQL update from the same weights (tests/learners/test_d3rlpy_parity.py).
Rewards enter as r * reward_scale + reward_shift: `IQLConfig.for_domain("antmaze")` gives
the paper's r - 1; for locomotion the paper scales by 1000 / (max - min episode return of
the dataset), which the caller computes and passes as `reward_scale`.

Note: the actor LR follows a cosine decay to 0 over `actor_lr_cosine_steps` actor updates,
as in the reference code's offline training; beyond that the actor no longer learns, so for
fine-tuning past it set `actor_lr_cosine_steps=0` (constant LR, as its online fine-tuning does).
Note: the policy is N(tanh(mu(s)), sigma) with a state-independent sigma, samples clipped to
the bounds (the reference code's `state_dependent_std=False`, `tanh_squash_distribution=False`).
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
    Critic,
    CriticEnsemble,
    GaussianActor,
    PolicyOutput,
    ValueNet,
    check_network_init,
    prepare_batch,
    soft_update,
    standardise,
)
from activerl.learners.protocol import LearnerDef, register
from activerl.learners.training import adam_step, check_config, make_train, unchanged_by_finetune

# The IQL paper's per-domain settings (its appendix, Table 5 and the reference configs).
_DOMAINS = {
    "locomotion": dict(expectile=0.7, temperature=3.0),
    "antmaze": dict(expectile=0.9, temperature=10.0, reward_shift=-1.0),
    "kitchen": dict(expectile=0.7, temperature=0.5),
}


@dataclasses.dataclass(frozen=True)
class IQLConfig:
    # --- IQL (defaults: the paper's Gym-MuJoCo locomotion settings) ---
    # tau of the expectile regression of V on Q; 0.5 is the mean, -> 1 the max
    expectile: float = 0.7
    # inverse temperature beta of the advantage weights exp(beta * A)
    temperature: float = 3.0
    # the advantage weights are clipped to at most this
    max_weight: float = 100.0
    # rewards enter the TD target as r * reward_scale + reward_shift
    reward_scale: float = 1.0
    reward_shift: float = 0.0
    # cosine decay of the actor LR over this many updates; 0 keeps it constant
    actor_lr_cosine_steps: int = 1_000_000
    # bounds of the policy's state-independent log-std
    log_std_min: float = -5.0
    log_std_max: float = 2.0
    # log_std = min + sigmoid(p) (max - min) (d3rlpy's parametrisation, starting at -1.5) instead
    # of the reference code's clip(p, min, max) (starting at 0); issue 45
    log_std_sigmoid: bool = False
    # the critic's target uses V after this update's value step (the reference code's order);
    # False: V before it, Q and V stepped from the same state (d3rlpy 2.8's order); issue 45
    q_target_after_value_step: bool = True
    # --- TD learning ---
    discount: float = 0.99
    # Polyak factor of the target critic
    tau: float = 0.005
    actor_lr: float = 3e-4
    critic_lr: float = 3e-4
    value_lr: float = 3e-4
    # --- Networks and data ---
    hidden_dims: tuple[int, ...] = (256, 256)
    batch_size: int = 256
    # standardise observations with the offline statistics
    normalize_obs: bool = True
    # initial weights (networks.NETWORK_INITS): "flax" (lecun-normal, zero biases) or "pytorch"
    # (uniform +-1/sqrt(fan_in), as d3rlpy and the reference codes' torch ports; issue 45)
    network_init: str = "flax"

    def __post_init__(self):
        check_config(self, positive=("temperature", "max_weight", "batch_size", "actor_lr", "critic_lr",
                                     "value_lr"), unit=("expectile", "discount", "tau"))
        check_network_init(self)
        if self.actor_lr_cosine_steps < 0:
            raise ValueError(f"Expect `IQLConfig.actor_lr_cosine_steps` >= 0, actually: "
                             f"{self.actor_lr_cosine_steps}")

    @staticmethod
    def for_domain(domain: str, **overrides) -> IQLConfig:
        """The IQL paper's settings for `domain` (locomotion, antmaze, kitchen), then overrides."""
        if domain not in _DOMAINS:
            raise ValueError(f"unknown IQL domain {domain!r}; known: {', '.join(sorted(_DOMAINS))}")
        return IQLConfig(**{**_DOMAINS[domain], **overrides})


class IQLState(flax.struct.PyTreeNode):
    actor: dict
    critic: dict  # 2 critics, member axis first
    target_critic: dict
    value: dict
    actor_opt: optax.OptState
    critic_opt: optax.OptState
    value_opt: optax.OptState
    step: jax.Array  # int32: updates done so far
    config: IQLConfig = flax.struct.field(pytree_node=False)
    spec: DataSpec = flax.struct.field(pytree_node=False)


def _actor(config: IQLConfig, spec: DataSpec) -> GaussianActor:
    return GaussianActor(config.hidden_dims, spec.act_dim, config.log_std_min, config.log_std_max,
                         config.network_init, config.log_std_sigmoid)


def _critic(config: IQLConfig) -> CriticEnsemble:
    return CriticEnsemble(config.hidden_dims, n=2, init_scheme=config.network_init)


def _value(config: IQLConfig) -> ValueNet:
    return ValueNet(config.hidden_dims, config.network_init)


def _actor_tx(config: IQLConfig) -> optax.GradientTransformation:
    if config.actor_lr_cosine_steps == 0:
        return optax.adam(config.actor_lr)
    return optax.adam(optax.cosine_decay_schedule(config.actor_lr, config.actor_lr_cosine_steps))


@functools.partial(jax.jit, static_argnames=("spec", "config"))
def init(key: jax.Array, spec: DataSpec, config: IQLConfig = IQLConfig()) -> IQLState:
    """A fresh state. Seeds: `jax.vmap(functools.partial(init, spec=spec, config=cfg))(keys)`."""
    actor_key, critic_key, value_key = jax.random.split(key, 3)
    obs, act = jnp.zeros((1, spec.obs_dim)), jnp.zeros((1, spec.act_dim))
    actor = _actor(config, spec).init(actor_key, obs)
    critic = _critic(config).init(critic_key, obs, act)
    value = _value(config).init(value_key, obs)
    return IQLState(
        actor=actor, critic=critic, target_critic=critic, value=value,
        actor_opt=_actor_tx(config).init(actor),
        critic_opt=optax.adam(config.critic_lr).init(critic),
        value_opt=optax.adam(config.value_lr).init(value),
        step=jnp.zeros((), jnp.int32), config=config, spec=spec,
    )


def expectile_loss(diff: jax.Array, expectile: float) -> jax.Array:
    """|tau - 1(diff < 0)| diff^2, elementwise."""
    return jnp.where(diff > 0, expectile, 1.0 - expectile) * diff**2


def expectile_value_loss(
    params, value_net: ValueNet, observations: jax.Array, q: jax.Array, expectile: float
) -> tuple[jax.Array, dict]:
    """IQL's value step, shared with BPPO: V(s) (`value_net` at `params`) regressed on the fixed
    targets `q` [B] by expectile loss."""
    v = value_net.apply(params, observations)
    loss = expectile_loss(q - v, expectile).mean()
    return loss, {"value/loss": loss, "value/v": v.mean()}


def v_target_critic_loss(
    params,
    critic_net: Critic | CriticEnsemble,
    value_net: ValueNet,
    value_params,
    batch: Batch,
    rewards: jax.Array,
    discount: float,
) -> tuple[jax.Array, dict]:
    """IQL's critic step, shared with BPPO: (rewards + gamma (1 - d) V(s') - Q(s, a))^2, averaged
    over the batch and summed over an ensemble's members (Q [E, B]; a single critic's [B] is one)."""
    next_v = value_net.apply(value_params, batch.next_observations)
    target = jax.lax.stop_gradient(rewards + discount * (1.0 - batch.terminals) * next_v)
    q = critic_net.apply(params, batch.observations, batch.actions)
    loss = ((q - target) ** 2).mean(-1).sum()
    return loss, {"critic/loss": loss, "critic/q": q.mean()}


def value_loss(params, state: IQLState, batch: Batch) -> tuple[jax.Array, dict]:
    q = _critic(state.config).apply(state.target_critic, batch.observations, batch.actions).min(0)
    return expectile_value_loss(params, _value(state.config), batch.observations, q, state.config.expectile)


def actor_loss(params, state: IQLState, batch: Batch) -> tuple[jax.Array, dict]:
    cfg = state.config
    q = _critic(cfg).apply(state.target_critic, batch.observations, batch.actions).min(0)
    v = _value(cfg).apply(state.value, batch.observations)
    weights = jnp.minimum(jnp.exp(cfg.temperature * (q - v)), cfg.max_weight)
    log_prob = _actor(cfg, state.spec).apply(params, batch.observations).log_prob(batch.actions)
    loss = -(jax.lax.stop_gradient(weights) * log_prob).mean()
    return loss, {"actor/loss": loss, "actor/weight": weights.mean(), "actor/log_prob": log_prob.mean()}


def critic_loss(params, state: IQLState, batch: Batch) -> tuple[jax.Array, dict]:
    cfg = state.config
    rewards = batch.rewards * cfg.reward_scale + cfg.reward_shift
    return v_target_critic_loss(params, _critic(cfg), _value(cfg), state.value, batch, rewards, cfg.discount)


@jax.jit
def update(state: IQLState, batch: Batch, key: jax.Array) -> tuple[IQLState, dict]:
    """One value, one actor and one critic step, then the target update (`key` is unused:
    IQL's update is deterministic given the batch). With `q_target_after_value_step=False` the
    critic's loss is taken on the state before the value step (d3rlpy's order)."""
    del key
    cfg = state.config
    batch = prepare_batch(state.spec, batch, cfg.normalize_obs)
    before = state

    # --- Update value ---
    (_, value_info), grads = jax.value_and_grad(value_loss, has_aux=True)(state.value, state, batch)
    value, value_opt = adam_step(optax.adam(cfg.value_lr), state.value, state.value_opt, grads)
    state = state.replace(value=value, value_opt=value_opt)

    # --- Update actor (advantage-weighted regression) ---
    (_, actor_info), grads = jax.value_and_grad(actor_loss, has_aux=True)(state.actor, state, batch)
    actor, actor_opt = adam_step(_actor_tx(cfg), state.actor, state.actor_opt, grads)

    # --- Update critic and target ---
    critic_state = state if cfg.q_target_after_value_step else before
    (_, critic_info), grads = jax.value_and_grad(critic_loss, has_aux=True)(state.critic, critic_state, batch)
    critic, critic_opt = adam_step(optax.adam(cfg.critic_lr), state.critic, state.critic_opt, grads)
    state = state.replace(actor=actor, actor_opt=actor_opt, critic=critic, critic_opt=critic_opt,
                          target_critic=soft_update(state.target_critic, critic, cfg.tau),
                          step=state.step + 1)
    return state, {**value_info, **actor_info, **critic_info}


def policy(state: IQLState, obs: jax.Array) -> PolicyOutput:
    return _actor(state.config, state.spec).apply(
        state.actor, standardise(state.spec, obs, state.config.normalize_obs))


train = make_train(update)
act, sample_actions, exploration_action = make_acting(policy)

DEFINITION = register(LearnerDef(
    name="iql", config_cls=IQLConfig, init=init, update=update, train=train, act=act,
    sample_actions=sample_actions, exploration_action=exploration_action,
    begin_finetune=unchanged_by_finetune, save=checkpoint.save, load=checkpoint.load, stochastic=True,
))
