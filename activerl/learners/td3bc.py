"""TD3+BC: TD3 with a behaviour-cloning term in the actor loss.

Paper: Fujimoto & Gu, "A Minimalist Approach to Offline Reinforcement Learning", NeurIPS 2021,
https://arxiv.org/abs/2106.06860. Reference code: https://github.com/sfujim/TD3_BC.

    critic: min over the 2 target critics at a' = clip(pi_targ(s') + clip(0.2 N, -0.5, 0.5))
    actor (every 2nd step): -lambda * Q1(s, pi(s)) + w (pi(s) - a)^2,  lambda = alpha / mean|Q1|

`bc_weight` w is 1 in TD3+BC. With w = 0 the actor loss is -lambda * Q1, TD3's actor loss scaled
by the positive, gradient-free lambda; Adam is invariant to such a scale (up to its epsilon), so
this is TD3 (the paper's online variant: "alpha = 0", its alpha being the BC weight).

One `update` is one critic step, plus the actor step and the soft target updates when
`step % policy_freq == 0` (so steps 0, 2, 4, ... update the actor, as in the reference).

Fine-tuning (the paper, after Beeson & Montana 2022, "Improving TD3-BC: Relaxed Policy
Constraint for Offline Learning and Stable Online Fine-Tuning"): after `begin_finetune(state,
total_steps)`, alpha = alpha0 * finetune_alpha_factor ** progress with progress =
clip((step - start) / total_steps, 0, 1), so the relative weight of the BC term decays
exponentially and smoothly by that factor (5) over the fine-tuning updates.

Note: the paper's reference code computed this decay as exp((1 / n * E) * log 5), an
operator-precedence error that reaches the cap after ~1,250 updates; `bc_alpha` is the intended
formula and is tested at its endpoints.
Note: an update equals d3rlpy 2.8's TD3PlusBC update from the same weights, batch and smoothing
noise (tests/learners/test_d3rlpy_parity.py); the initial weights differ unless
`network_init="pytorch"` (issue 45).
Note: observations are standardised with the offline statistics in `spec`, also while
fine-tuning on a growing buffer (the reference code refit them on the new data, a bug).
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
    DeterministicActor,
    PolicyOutput,
    check_network_init,
    first_member,
    prepare_batch,
    soft_update,
    standardise,
)
from activerl.learners.protocol import LearnerDef, register
from activerl.learners.training import adam_step, check_config, make_train


@dataclasses.dataclass(frozen=True)
class TD3BCConfig:
    # --- TD3+BC ---
    # weight of the Q term relative to the BC term (lambda = alpha / mean |Q|)
    alpha: float = 2.5
    # std of the target-policy smoothing noise, in unit action space
    policy_noise: float = 0.2
    # the smoothing noise is clipped to +-noise_clip
    noise_clip: float = 0.5
    # the actor and the targets are updated every policy_freq critic steps
    policy_freq: int = 2
    # weight of the BC term; 0 turns TD3+BC into TD3 (the paper's online variant, "alpha = 0")
    bc_weight: float = 1.0
    # --- Fine-tuning ---
    # alpha is multiplied by this factor, smoothly, over the fine-tuning updates (the paper: 5)
    finetune_alpha_factor: float = 5.0
    # std of the Gaussian exploration noise online (TD3's expl_noise), unit action space
    exploration_noise: float = 0.1
    # --- TD3 ---
    discount: float = 0.99
    # Polyak factor of the target networks
    tau: float = 0.005
    actor_lr: float = 3e-4
    critic_lr: float = 3e-4
    # --- Networks and data ---
    hidden_dims: tuple[int, ...] = (256, 256)
    # LayerNorm in the critics' hidden layers (not in TD3+BC; RLPD / ReBRAC use it): on our
    # walker2d-medium data plain TD3+BC's Q grows past any achievable return from ~50k offline
    # updates on (benchmarks/RESULTS.md); with it Q settles at the data's discounted return
    critic_layer_norm: bool = False
    batch_size: int = 256
    # standardise observations with the offline statistics (TD3+BC's state normalisation)
    normalize_obs: bool = True
    # initial weights (networks.NETWORK_INITS): "flax" (lecun-normal, zero biases) or "pytorch"
    # (uniform +-1/sqrt(fan_in), as d3rlpy and the reference codes' torch ports; issue 45)
    network_init: str = "flax"

    def __post_init__(self):
        check_config(self, positive=("policy_freq", "batch_size", "actor_lr", "critic_lr",
                                     "finetune_alpha_factor"),
                     unit=("discount", "tau"))
        check_network_init(self)
        for name in ("alpha", "bc_weight", "policy_noise", "noise_clip", "exploration_noise"):
            if getattr(self, name) < 0:
                raise ValueError(f"Expect `TD3BCConfig.{name}` >= 0, actually: {getattr(self, name)}")


class TD3BCState(flax.struct.PyTreeNode):
    actor: dict  # actor params
    critic: dict  # critic ensemble params, member axis first
    target_actor: dict
    target_critic: dict
    actor_opt: optax.OptState
    critic_opt: optax.OptState
    step: jax.Array  # int32: updates done so far
    finetune_start: jax.Array  # int32: `step` when fine-tuning began
    finetune_steps: jax.Array  # int32: length of the alpha schedule; 0 = not fine-tuning
    config: TD3BCConfig = flax.struct.field(pytree_node=False)
    spec: DataSpec = flax.struct.field(pytree_node=False)


def _actor(config: TD3BCConfig, spec: DataSpec) -> DeterministicActor:
    return DeterministicActor(config.hidden_dims, spec.act_dim, config.network_init)


def _critic(config: TD3BCConfig) -> CriticEnsemble:
    return CriticEnsemble(config.hidden_dims, n=2, layer_norm=config.critic_layer_norm,
                          init_scheme=config.network_init)


def _first_critic(config: TD3BCConfig) -> Critic:
    """The ensemble's first member alone: the actor loss needs only Q1, and evaluating both
    members (then dropping one) cost 6% of an update in products whose gradients are zero."""
    return Critic(config.hidden_dims, config.critic_layer_norm, config.network_init)


@functools.partial(jax.jit, static_argnames=("spec", "config"))
def init(key: jax.Array, spec: DataSpec, config: TD3BCConfig = TD3BCConfig()) -> TD3BCState:
    """A fresh state. Seeds: `jax.vmap(functools.partial(init, spec=spec, config=cfg))(keys)`."""
    actor_key, critic_key = jax.random.split(key)
    obs, act = jnp.zeros((1, spec.obs_dim)), jnp.zeros((1, spec.act_dim))
    actor = _actor(config, spec).init(actor_key, obs)
    critic = _critic(config).init(critic_key, obs, act)
    zero = jnp.zeros((), jnp.int32)
    return TD3BCState(
        actor=actor, critic=critic, target_actor=actor, target_critic=critic,
        actor_opt=optax.adam(config.actor_lr).init(actor),
        critic_opt=optax.adam(config.critic_lr).init(critic),
        step=zero, finetune_start=zero, finetune_steps=zero, config=config, spec=spec,
    )


def bc_alpha(config: TD3BCConfig, progress: jax.Array) -> jax.Array:
    """alpha at fine-tuning progress in [0, 1] (clipped): alpha0 * factor ** progress."""
    return config.alpha * config.finetune_alpha_factor ** jnp.clip(progress, 0.0, 1.0)


def finetune_progress(state: TD3BCState) -> jax.Array:
    """clip((step - start) / total_steps, 0, 1) once fine-tuning has begun, else 0."""
    elapsed = (state.step - state.finetune_start).astype(jnp.float32)
    progress = jnp.where(state.finetune_steps > 0, elapsed / jnp.maximum(state.finetune_steps, 1), 0.0)
    return jnp.clip(progress, 0.0, 1.0)


def begin_finetune(state: TD3BCState, total_steps: int) -> TD3BCState:
    """From now on alpha grows from alpha0 to alpha0 * factor over `total_steps` updates."""
    if not isinstance(total_steps, int) or total_steps <= 0:
        raise ValueError(f"Expect `total_steps` to be a positive int, actually: {total_steps!r}")
    return state.replace(finetune_start=state.step,
                         finetune_steps=jnp.full_like(state.step, total_steps))


def critic_loss(params, state: TD3BCState, batch: Batch, key: jax.Array) -> tuple[jax.Array, dict]:
    cfg = state.config
    noise = cfg.policy_noise * jax.random.normal(key, batch.actions.shape)
    noise = jnp.clip(noise, -cfg.noise_clip, cfg.noise_clip)
    next_actions = _actor(cfg, state.spec).apply(state.target_actor, batch.next_observations).mean
    next_actions = jnp.clip(next_actions + noise, -1.0, 1.0)
    next_q = _critic(cfg).apply(state.target_critic, batch.next_observations, next_actions)  # [2, B]
    target = batch.rewards + cfg.discount * (1.0 - batch.terminals) * next_q.min(0)
    q = _critic(cfg).apply(params, batch.observations, batch.actions)  # [2, B]
    loss = ((q - jax.lax.stop_gradient(target)) ** 2).mean(1).sum()
    return loss, {"critic/loss": loss, "critic/q": q.mean()}


def actor_loss(params, state: TD3BCState, batch: Batch) -> tuple[jax.Array, dict]:
    cfg = state.config
    pi = _actor(cfg, state.spec).apply(params, batch.observations).mean
    q = _first_critic(cfg).apply(first_member(state.critic), batch.observations, pi)  # [B]
    alpha = bc_alpha(cfg, finetune_progress(state))
    lmbda = jax.lax.stop_gradient(alpha / jnp.abs(q).mean())
    bc_mse = ((pi - batch.actions) ** 2).mean()
    loss = -lmbda * q.mean() + cfg.bc_weight * bc_mse
    return loss, {"actor/loss": loss, "actor/bc_mse": bc_mse, "actor/lambda": lmbda, "actor/alpha": alpha}


_ACTOR_KEYS = ("actor/loss", "actor/bc_mse", "actor/lambda", "actor/alpha")


@jax.jit
def update(state: TD3BCState, batch: Batch, key: jax.Array) -> tuple[TD3BCState, dict]:
    """One critic step, and on every `policy_freq`-th step one actor step + target updates.

    On critic-only steps the `actor/*` metrics are 0 and `actor/updated` is 0; average them
    as sum(x) / sum(actor/updated).
    """
    cfg = state.config
    batch = prepare_batch(state.spec, batch, cfg.normalize_obs)

    # --- Update critic ---
    (_, critic_info), grads = jax.value_and_grad(critic_loss, has_aux=True)(state.critic, state, batch, key)
    critic, critic_opt = adam_step(optax.adam(cfg.critic_lr), state.critic, state.critic_opt, grads)
    state = state.replace(critic=critic, critic_opt=critic_opt)

    # --- Update actor and targets (delayed) ---
    def actor_step(state):
        (_, info), grads = jax.value_and_grad(actor_loss, has_aux=True)(state.actor, state, batch)
        actor, actor_opt = adam_step(optax.adam(cfg.actor_lr), state.actor, state.actor_opt, grads)
        state = state.replace(
            actor=actor, actor_opt=actor_opt,
            target_actor=soft_update(state.target_actor, actor, cfg.tau),
            target_critic=soft_update(state.target_critic, state.critic, cfg.tau),
        )
        return state, {**info, "actor/updated": jnp.ones(())}

    def skip(state):
        return state, {**{k: jnp.zeros(()) for k in _ACTOR_KEYS}, "actor/updated": jnp.zeros(())}

    state, actor_info = jax.lax.cond(state.step % cfg.policy_freq == 0, actor_step, skip, state)
    return state.replace(step=state.step + 1), {**critic_info, **actor_info}


def policy(state: TD3BCState, obs: jax.Array) -> PolicyOutput:
    """pi(s) in unit action space, for raw observations."""
    return _actor(state.config, state.spec).apply(
        state.actor, standardise(state.spec, obs, state.config.normalize_obs))


train = make_train(update)
act, sample_actions, exploration_action = make_acting(policy)

DEFINITION = register(LearnerDef(
    name="td3bc", config_cls=TD3BCConfig, init=init, update=update, train=train, act=act,
    sample_actions=sample_actions, exploration_action=exploration_action,
    begin_finetune=begin_finetune, save=checkpoint.save, load=checkpoint.load, stochastic=False,
))

__all__ = ["TD3BCConfig", "TD3BCState", "init", "update", "train", "act", "sample_actions",
           "exploration_action", "begin_finetune", "bc_alpha"]
