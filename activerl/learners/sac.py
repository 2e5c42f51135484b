"""SAC: soft actor-critic with twin critics and an auto-tuned entropy temperature.

Paper: Haarnoja, Zhou, Hartikainen, Tucker, Ha, Tan, Kumar, Zhu, Gupta, Abbeel & Levine,
"Soft Actor-Critic Algorithms and Applications", 2018, https://arxiv.org/abs/1812.05905.
Reference code: https://github.com/haarnoja/sac (and rlkit's `SACTrainer`, which D4RL used to
train its medium behaviour policies).

    critic_i: (r + gamma (1 - d) (min_j Q_targ_j(s', a') - alpha log pi(a'|s')) - Q_i(s, a))^2,
              a' ~ pi(.|s')
    actor:    E[ alpha log pi(a|s) - min_i Q_i(s, a) ],  a ~ pi(.|s) reparameterised
    alpha:    log alpha * (entropy - target_entropy),  target_entropy = -act_dim by default

One `update` is one critic step, then one actor step scored by the *updated* critics, then one
temperature step on the actor's entropy, then the soft target update (the order of RLPD and
CleanRL; rlkit computes all three losses from the same state, a negligible difference).

Here SAC is used online, to train the behaviour policies of the locomotion datasets
(`activerl.behavior.training`), so observations are not standardised by default
(`normalize_obs=False`, as the SAC paper); it also satisfies the offline learner protocol.
Fine-tuning uses the same update, so `begin_finetune` changes nothing.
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
    CriticEnsemble,
    PolicyOutput,
    TanhGaussianActor,
    check_network_init,
    prepare_batch,
    soft_update,
    standardise,
)
from activerl.learners.protocol import LearnerDef, register
from activerl.learners.training import adam_step, check_config, make_train, unchanged_by_finetune


@dataclasses.dataclass(frozen=True)
class SACConfig:
    # --- SAC (defaults: the SAC paper's Table 1) ---
    discount: float = 0.99
    # Polyak factor of the target critics
    tau: float = 0.005
    actor_lr: float = 3e-4
    critic_lr: float = 3e-4
    # learning rate of log alpha
    entropy_lr: float = 3e-4
    # initial temperature alpha (the reference code starts at 1)
    initial_alpha: float = 1.0
    # entropy the temperature is tuned towards; None means -act_dim (the paper's heuristic)
    target_entropy: float | None = None
    # bounds of the policy's state-dependent log-std (the reference code's)
    log_std_min: float = -20.0
    log_std_max: float = 2.0
    # --- Networks and data ---
    hidden_dims: tuple[int, ...] = (256, 256)
    batch_size: int = 256
    # standardise observations with the statistics in the DataSpec (off: online SAC has none)
    normalize_obs: bool = False
    # initial weights (networks.NETWORK_INITS): "flax" (lecun-normal, zero biases) or "pytorch"
    # (uniform +-1/sqrt(fan_in), as d3rlpy and the reference codes' torch ports; issue 45)
    network_init: str = "flax"

    def __post_init__(self):
        check_config(self, positive=("actor_lr", "critic_lr", "entropy_lr", "initial_alpha", "batch_size"),
                     unit=("discount", "tau"))
        check_network_init(self)
        if not self.log_std_min < self.log_std_max:
            raise ValueError(f"Expect `SACConfig.log_std_min` < `log_std_max`, actually: "
                             f"{self.log_std_min} >= {self.log_std_max}")


class SACState(flax.struct.PyTreeNode):
    actor: dict
    critic: dict  # 2 critics, member axis first
    target_critic: dict
    log_alpha: jax.Array  # temperature, log
    actor_opt: optax.OptState
    critic_opt: optax.OptState
    alpha_opt: optax.OptState
    step: jax.Array  # int32: updates done so far
    config: SACConfig = flax.struct.field(pytree_node=False)
    spec: DataSpec = flax.struct.field(pytree_node=False)


def actor_network(config, spec: DataSpec) -> TanhGaussianActor:
    """SAC's actor for any config with `hidden_dims`, `log_std_min`, `log_std_max` and
    `network_init` (CQL's too)."""
    return TanhGaussianActor(config.hidden_dims, spec.act_dim, config.log_std_min, config.log_std_max,
                             config.network_init)


def critic_network(config) -> CriticEnsemble:
    """SAC's twin critics for any config with `hidden_dims` and `network_init` (CQL's too)."""
    return CriticEnsemble(config.hidden_dims, n=2, init_scheme=config.network_init)


def target_entropy(config: SACConfig, spec: DataSpec) -> float:
    return -float(spec.act_dim) if config.target_entropy is None else float(config.target_entropy)


@functools.partial(jax.jit, static_argnames=("spec", "config"))
def init(key: jax.Array, spec: DataSpec, config: SACConfig = SACConfig()) -> SACState:
    """A fresh state. Seeds: `jax.vmap(functools.partial(init, spec=spec, config=cfg))(keys)`."""
    actor_key, critic_key = jax.random.split(key)
    obs, act = jnp.zeros((1, spec.obs_dim)), jnp.zeros((1, spec.act_dim))
    actor = actor_network(config, spec).init(actor_key, obs)
    critic = critic_network(config).init(critic_key, obs, act)
    log_alpha = jnp.log(jnp.asarray(config.initial_alpha, jnp.float32))
    return SACState(
        actor=actor, critic=critic, target_critic=critic, log_alpha=log_alpha,
        actor_opt=optax.adam(config.actor_lr).init(actor),
        critic_opt=optax.adam(config.critic_lr).init(critic),
        alpha_opt=optax.adam(config.entropy_lr).init(log_alpha),
        step=jnp.zeros((), jnp.int32), config=config, spec=spec,
    )


def critic_loss(params, state: SACState, batch: Batch, key: jax.Array) -> tuple[jax.Array, dict]:
    cfg = state.config
    next_pi = actor_network(cfg, state.spec).apply(state.actor, batch.next_observations)
    next_actions, next_log_prob = next_pi.sample_and_log_prob(key)
    next_q = critic_network(cfg).apply(state.target_critic, batch.next_observations, next_actions)
    next_q = next_q.min(0)  # [B]
    soft_next = next_q - jnp.exp(state.log_alpha) * next_log_prob
    target = jax.lax.stop_gradient(batch.rewards + cfg.discount * (1.0 - batch.terminals) * soft_next)
    q = critic_network(cfg).apply(params, batch.observations, batch.actions)  # [2, B]
    loss = ((q - target) ** 2).mean(1).sum()
    return loss, {"critic/loss": loss, "critic/q": q.mean(), "critic/target": target.mean()}


def actor_loss(params, state: SACState, batch: Batch, key: jax.Array) -> tuple[jax.Array, dict]:
    cfg = state.config
    pi = actor_network(cfg, state.spec).apply(params, batch.observations)
    actions, log_prob = pi.sample_and_log_prob(key)
    q = critic_network(cfg).apply(state.critic, batch.observations, actions).min(0)  # [B]
    alpha = jnp.exp(state.log_alpha)
    loss = (alpha * log_prob - q).mean()
    return loss, {"actor/loss": loss, "actor/entropy": -log_prob.mean(), "actor/alpha": alpha}


def temperature_loss(log_alpha, state: SACState, entropy: jax.Array) -> jax.Array:
    """alpha grows while the policy's entropy is below the target, and shrinks above it."""
    return log_alpha * jax.lax.stop_gradient(entropy - target_entropy(state.config, state.spec))


@jax.jit
def update(state: SACState, batch: Batch, key: jax.Array) -> tuple[SACState, dict]:
    """One critic, one actor and one temperature step, then the soft target update."""
    cfg = state.config
    batch = prepare_batch(state.spec, batch, cfg.normalize_obs)
    critic_key, actor_key = jax.random.split(key)

    # --- Update critics ---
    (_, critic_info), grads = jax.value_and_grad(critic_loss, has_aux=True)(
        state.critic, state, batch, critic_key)
    critic, critic_opt = adam_step(optax.adam(cfg.critic_lr), state.critic, state.critic_opt, grads)
    state = state.replace(critic=critic, critic_opt=critic_opt)

    # --- Update actor (scored by the updated critics) ---
    (_, actor_info), grads = jax.value_and_grad(actor_loss, has_aux=True)(
        state.actor, state, batch, actor_key)
    actor, actor_opt = adam_step(optax.adam(cfg.actor_lr), state.actor, state.actor_opt, grads)

    # --- Update temperature ---
    grad = jax.grad(temperature_loss)(state.log_alpha, state, actor_info["actor/entropy"])
    log_alpha, alpha_opt = adam_step(optax.adam(cfg.entropy_lr), state.log_alpha, state.alpha_opt, grad)

    # --- Update target critics ---
    state = state.replace(actor=actor, actor_opt=actor_opt, log_alpha=log_alpha, alpha_opt=alpha_opt,
                          target_critic=soft_update(state.target_critic, critic, cfg.tau),
                          step=state.step + 1)
    return state, {**critic_info, **actor_info}


def policy(state: SACState, obs: jax.Array) -> PolicyOutput:
    """The tanh-Gaussian policy in unit action space, for raw observations."""
    return actor_network(state.config, state.spec).apply(
        state.actor, standardise(state.spec, obs, state.config.normalize_obs))


train = make_train(update)
act, sample_actions, exploration_action = make_acting(policy)

DEFINITION = register(LearnerDef(
    name="sac", config_cls=SACConfig, init=init, update=update, train=train, act=act,
    sample_actions=sample_actions, exploration_action=exploration_action,
    begin_finetune=unchanged_by_finetune, save=checkpoint.save, load=checkpoint.load, stochastic=True,
))

__all__ = ["SACConfig", "SACState", "init", "update", "train", "act", "sample_actions",
           "exploration_action", "target_entropy"]
