"""CQL: conservative Q-learning on a SAC backbone, with a fixed or a Lagrange-tuned penalty.

Paper: Kumar, Zhou, Tucker & Levine, "Conservative Q-Learning for Offline Reinforcement
Learning", NeurIPS 2020, https://arxiv.org/abs/2006.04779.
Reference code: https://github.com/aviralkumar2907/CQL (CQL(H), `min_q_version=3`).

    critic_i: (r' + gamma (1 - d) min_j Q_targ_j(s', a'))^2 error, a' ~ pi(s'),
              r' = r * reward_scale + reward_shift,
              + cql_alpha * (temp * logsumexp_a(Q_i(s, a) / temp) - Q_i(s, a_data))
    actor:    E[ alpha log pi(a|s) - min_i Q_i(s, a) ],  alpha tuned to entropy -|A| (SAC)

The logsumexp over continuous actions is estimated by importance sampling over
`cql_n_actions` uniform actions, actions from pi(.|s) and from pi(.|s'), each divided by its
proposal density. It is taken per critic (member axis first, `[E, 3M, B]`), never across them.
With `cql_lagrange=True` the penalty becomes alpha' * (cql_alpha * gap - cql_target_gap), with
alpha' = exp(log alpha') tuned by dual ascent (the paper's Lagrange variant, in the reference
code's form; the reference code also clips alpha' to [0, 1e6], a no-op for an exponential).

One `update` computes the critic, actor and temperature losses from the same state (as the
reference code does), applies one step of each, then the soft target update. The actor and
temperature losses are SAC's own (`activerl.learners.sac`); only the critic differs.

Note: the pi(.|s') candidates are scored by Q at s, as in the reference code: they are just
another proposal with a known density, so the estimate stays valid.
Note: the target uses no entropy bonus (the reference code's `deterministic_backup=True`),
and networks are 256x256 (the CQL paper used 3 hidden layers) for parity with the others.
Note: the reference code's first 40k "policy_eval_start" steps of pure BC are not done.
Note: d3rlpy 2.8's CQL computes the same conservative gap from the same proposals (checked in
tests/learners/test_d3rlpy_parity.py) but differs elsewhere: its target backs up the mean action
tanh(mu(s')) (ours and the reference code a sample), it always uses the Lagrange form
alpha' * cql_alpha * (gap - threshold) (alpha' fixed at 1 when its learning rate is 0, which
`d3rlpy_peer.make_algo` sets for our fixed-weight default), and it steps the critic, then the
temperature, then the actor scored by the updated critic and temperature (ours: all three from
the same state, as the reference code).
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
    PolicyOutput,
    check_network_init,
    prepare_batch,
    soft_update,
    standardise,
)
from activerl.learners.protocol import LearnerDef, register
from activerl.learners.sac import actor_loss, actor_network, critic_network, temperature_loss
from activerl.learners.training import adam_step, check_config, make_train, unchanged_by_finetune


@dataclasses.dataclass(frozen=True)
class CQLConfig:
    # --- CQL ---
    # weight of the conservative penalty (the reference code's min_q_weight)
    cql_alpha: float = 5.0
    # sampled actions per proposal (uniform, pi(s), pi(s')) in the logsumexp estimate
    cql_n_actions: int = 10
    # temperature of the logsumexp
    cql_temperature: float = 1.0
    # tune the penalty weight by dual descent towards cql_target_gap (Lagrange variant)
    cql_lagrange: bool = False
    # target of logsumexp Q - Q(data) for the Lagrange variant (the reference lagrange_thresh)
    cql_target_gap: float = 10.0
    # learning rate of log alpha' in the Lagrange variant
    cql_alpha_lr: float = 3e-4
    # rewards enter the TD target as r * reward_scale + reward_shift (sparse 0/1 rewards sit
    # below the penalty's pull on Q: Cal-QL's antmaze recipe scales them by 10)
    reward_scale: float = 1.0
    reward_shift: float = 0.0
    # --- SAC ---
    discount: float = 0.99
    # Polyak factor of the target critics
    tau: float = 0.005
    actor_lr: float = 1e-4
    critic_lr: float = 3e-4
    # learning rate of the SAC temperature log alpha
    entropy_lr: float = 1e-4
    # entropy the temperature is tuned towards; None means -act_dim (SAC's heuristic)
    target_entropy: float | None = None
    # bounds of the policy's log-std (SAC)
    log_std_min: float = -20.0
    log_std_max: float = 2.0
    # --- Networks and data ---
    hidden_dims: tuple[int, ...] = (256, 256)
    batch_size: int = 256
    # standardise observations with the offline statistics
    normalize_obs: bool = True
    # initial weights (networks.NETWORK_INITS): "flax" (lecun-normal, zero biases) or "pytorch"
    # (uniform +-1/sqrt(fan_in), as d3rlpy and the reference codes' torch ports; issue 45)
    network_init: str = "flax"

    def __post_init__(self):
        check_config(self, positive=("cql_n_actions", "cql_temperature", "cql_alpha_lr", "actor_lr",
                                     "critic_lr", "entropy_lr", "batch_size"), unit=("discount", "tau"))
        check_network_init(self)
        if self.cql_alpha < 0:
            raise ValueError(f"Expect `CQLConfig.cql_alpha` >= 0, actually: {self.cql_alpha}")


class CQLState(flax.struct.PyTreeNode):
    actor: dict
    critic: dict  # 2 critics, member axis first
    target_critic: dict
    log_alpha: jax.Array  # SAC temperature, log
    log_alpha_prime: jax.Array  # CQL penalty multiplier (Lagrange variant), log
    actor_opt: optax.OptState
    critic_opt: optax.OptState
    alpha_opt: optax.OptState
    alpha_prime_opt: optax.OptState
    step: jax.Array  # int32: updates done so far
    config: CQLConfig = flax.struct.field(pytree_node=False)
    spec: DataSpec = flax.struct.field(pytree_node=False)


@functools.partial(jax.jit, static_argnames=("spec", "config"))
def init(key: jax.Array, spec: DataSpec, config: CQLConfig = CQLConfig()) -> CQLState:
    """A fresh state. Seeds: `jax.vmap(functools.partial(init, spec=spec, config=cfg))(keys)`."""
    actor_key, critic_key = jax.random.split(key)
    obs, act = jnp.zeros((1, spec.obs_dim)), jnp.zeros((1, spec.act_dim))
    actor = actor_network(config, spec).init(actor_key, obs)
    critic = critic_network(config).init(critic_key, obs, act)
    zero = jnp.zeros(())
    return CQLState(
        actor=actor, critic=critic, target_critic=critic, log_alpha=zero, log_alpha_prime=zero,
        actor_opt=optax.adam(config.actor_lr).init(actor),
        critic_opt=optax.adam(config.critic_lr).init(critic),
        alpha_opt=optax.adam(config.entropy_lr).init(zero),
        alpha_prime_opt=optax.adam(config.cql_alpha_lr).init(zero),
        step=jnp.zeros((), jnp.int32), config=config, spec=spec,
    )


def penalty(config: CQLConfig, gap: jax.Array, log_alpha_prime: jax.Array) -> jax.Array:
    """cql_alpha * gap, or alpha' * (cql_alpha * gap - cql_target_gap) (reference code's form)."""
    if not config.cql_lagrange:
        return config.cql_alpha * gap
    return jnp.exp(log_alpha_prime) * (config.cql_alpha * gap - config.cql_target_gap)


def critic_loss(params, state: CQLState, batch: Batch, key: jax.Array) -> tuple[jax.Array, dict]:
    cfg, spec = state.config, state.spec
    n, (b, a_dim) = cfg.cql_n_actions, batch.actions.shape
    target_key, rand_key, curr_key, next_key = jax.random.split(key, 4)
    actor = actor_network(cfg, spec)
    pi_s = actor.apply(state.actor, batch.observations)
    pi_next = actor.apply(state.actor, batch.next_observations)

    # --- Bellman target ---
    next_actions, _ = pi_next.sample_and_log_prob(target_key)
    next_q = critic_network(cfg).apply(state.target_critic, batch.next_observations, next_actions).min(0)
    rewards = batch.rewards * cfg.reward_scale + cfg.reward_shift
    target = jax.lax.stop_gradient(rewards + cfg.discount * (1.0 - batch.terminals) * next_q)

    # --- CQL proposals: uniform, pi(.|s), pi(.|s'), each with its log-density ---
    rand = jax.random.uniform(rand_key, (n, b, a_dim), minval=-1.0, maxval=1.0)
    rand_logp = jnp.full((n, b), -a_dim * jnp.log(2.0))
    curr, curr_logp = jax.vmap(pi_s.sample_and_log_prob)(jax.random.split(curr_key, n))  # [M, B, A]
    nxt, nxt_logp = jax.vmap(pi_next.sample_and_log_prob)(jax.random.split(next_key, n))
    proposals = jax.lax.stop_gradient(jnp.concatenate([rand, curr, nxt]))  # [3M, B, A]
    logp = jax.lax.stop_gradient(jnp.concatenate([rand_logp, curr_logp, nxt_logp]))  # [3M, B]

    # One critic call for the data actions and all proposals: [E, 1 + 3M, B].
    actions = jnp.concatenate([batch.actions[None], proposals])
    obs = jnp.broadcast_to(batch.observations, (actions.shape[0], b, spec.obs_dim))
    q_all = critic_network(cfg).apply(params, obs, actions)
    q_data, q_prop = q_all[:, 0], q_all[:, 1:]  # [E, B], [E, 3M, B]
    bellman = ((q_data - target) ** 2).mean(1)  # [E]
    lse = cfg.cql_temperature * jax.nn.logsumexp((q_prop - logp) / cfg.cql_temperature, axis=1)
    gap = (lse - q_data).mean(1)  # [E]
    loss = (bellman + penalty(cfg, gap, jax.lax.stop_gradient(state.log_alpha_prime))).sum()
    return loss, {"critic/loss": loss, "critic/bellman": bellman.sum(), "critic/cql_gap": gap.mean(),
                  "critic/q": q_data.mean(), "critic/alpha_prime": jnp.exp(state.log_alpha_prime)}


def alpha_prime_loss(log_alpha_prime, state: CQLState, gap: jax.Array) -> jax.Array:
    """Dual ascent on alpha': it grows while cql_alpha * gap exceeds the target (Lagrange)."""
    return -penalty(state.config, gap, log_alpha_prime)


@jax.jit
def update(state: CQLState, batch: Batch, key: jax.Array) -> tuple[CQLState, dict]:
    """One critic, actor, temperature (and alpha') step from the same state; target update."""
    cfg = state.config
    batch = prepare_batch(state.spec, batch, cfg.normalize_obs)
    critic_key, actor_key = jax.random.split(key)

    (_, critic_info), critic_grads = jax.value_and_grad(critic_loss, has_aux=True)(
        state.critic, state, batch, critic_key)
    (_, actor_info), actor_grads = jax.value_and_grad(actor_loss, has_aux=True)(
        state.actor, state, batch, actor_key)
    alpha_grad = jax.grad(temperature_loss)(state.log_alpha, state, actor_info["actor/entropy"])

    # --- Apply the steps ---
    critic, critic_opt = adam_step(optax.adam(cfg.critic_lr), state.critic, state.critic_opt, critic_grads)
    actor, actor_opt = adam_step(optax.adam(cfg.actor_lr), state.actor, state.actor_opt, actor_grads)
    log_alpha, alpha_opt = adam_step(optax.adam(cfg.entropy_lr), state.log_alpha, state.alpha_opt, alpha_grad)
    log_alpha_prime, alpha_prime_opt = state.log_alpha_prime, state.alpha_prime_opt
    if cfg.cql_lagrange:
        grad = jax.grad(alpha_prime_loss)(state.log_alpha_prime, state, critic_info["critic/cql_gap"])
        log_alpha_prime, alpha_prime_opt = adam_step(optax.adam(cfg.cql_alpha_lr), log_alpha_prime,
                                                     alpha_prime_opt, grad)
    state = state.replace(
        critic=critic, critic_opt=critic_opt, actor=actor, actor_opt=actor_opt,
        log_alpha=log_alpha, alpha_opt=alpha_opt,
        log_alpha_prime=log_alpha_prime, alpha_prime_opt=alpha_prime_opt,
        target_critic=soft_update(state.target_critic, critic, cfg.tau), step=state.step + 1,
    )
    return state, {**critic_info, **actor_info}


def policy(state: CQLState, obs: jax.Array) -> PolicyOutput:
    return actor_network(state.config, state.spec).apply(
        state.actor, standardise(state.spec, obs, state.config.normalize_obs))


train = make_train(update)
act, sample_actions, exploration_action = make_acting(policy)

DEFINITION = register(LearnerDef(
    name="cql", config_cls=CQLConfig, init=init, update=update, train=train, act=act,
    sample_actions=sample_actions, exploration_action=exploration_action,
    begin_finetune=unchanged_by_finetune, save=checkpoint.save, load=checkpoint.load, stochastic=True,
))
