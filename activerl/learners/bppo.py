"""BPPO: behaviour proximal policy optimisation, PPO's clipped objective run offline from BC.

Paper: Zhuang, Lei, Liu, Wang & Guo, "Behavior Proximal Policy Optimization", ICLR 2023,
https://arxiv.org/abs/2302.11312. Reference code: https://github.com/Dragon-Zhuang/BPPO.

    value:  (Q_targ(s, a) - V(s))^2                   V(s) -> E_{a ~ data}[Q(s, a)] = V^beta(s)
    critic: (r + gamma (1 - d) V(s') - Q(s, a))^2     the SARSA target, in expectation over a'
    BC   (step < ppo_start):  -log pi(a | s)
    PPO  (step >= ppo_start): -E[min(rho A, clip(rho, 1 - eps_k, 1 + eps_k) A)] - c H(pi),
         a ~ pi_old(s), rho = pi(a | s) / pi_old(a | s), A = Q_targ(s, clip(a)) - V(s),
         normalised per batch, then weighted omega (A > 0) or 1 - omega (A <= 0)

One `update` is one value, one critic and one actor step, all from the same state, then the
soft target update. The actor step is BC while `step < ppo_start` and a PPO step after;
`ppo_start` starts at `bc_steps`, and `begin_finetune` brings it forward to the current step, so
with `offline_steps <= bc_steps` the offline phase is BC (with Q and V fitted beside it) and the
active phase is BPPO, as in the legged-robot experiment of this project's paper. Q and V keep
fitting on the current buffer during PPO. pi_old starts as pi_beta (the policy at `ppo_start`)
and is replaced by pi every `k_steps` PPO steps; BC and PPO have their own Adam states (the
reference code starts the PPO optimiser afresh from the BC weights).

Note: Q is learned without the data's next action. The reference code's target is
r + gamma (1 - d) Q_targ(s', a') with the dataset's a', and its V regresses Monte Carlo returns;
our transitions carry neither a' nor returns (the shared Batch, buffer and Minari files would all
need the column, and the last transition of a truncated episode has no a'). V instead regresses
Q_targ at the data's actions by squared error (IQL's value step at expectile 0.5), whose
minimiser is E_{a ~ data}[Q(s, a)], and Q bootstraps from V(s'): in expectation over a' this is
the SARSA target, so Q and V estimate Q^beta and V^beta, the advantage BPPO needs.
`value_expectile` > 0.5 makes V IQL's optimistic upper expectile instead.
Note: pi_old is replaced every `k_steps` PPO steps (`old_policy_update` "always"), or at those
steps only where pi's deterministic action scores a higher Q_targ than pi_old's on the batch
("q_improves"). The reference code replaces it when an online evaluation of pi improves, which
needs the environment during training (and would spend interactions outside the budget); while
pi_old stays, the clip keeps pi near it.
Note: the clip range and the PPO LR decay per PPO step for `decay_steps` steps, then stay:
eps_k = clip_ratio * clip_decay ** min(k, decay_steps), likewise the LR with `lr_decay` (the
reference code: clip x 0.96 per step and LR x 0.98 every 2nd step, for its first 200 steps;
0.99 per step ends within 1% of its LR). Its gradient-norm clip (0.5) is `max_grad_norm`.
Note: the policy is N(tanh(mu(s)), sigma) with a state-independent sigma (the reference code's
sigma is state-dependent; we keep its log-std bounds [-5, 0]). The PPO sample is unclipped in the
ratio (a true density ratio) and clipped to [-1, 1] where Q scores it (the reference code scores
the unclipped sample, outside the data Q was fitted on).
Note: one Q network with a Polyak target updated every step (the reference: every 2nd step);
networks 256x256 for the CPU (the paper: 1024x1024 policy and Q, 3 x 512 V); observations
standardised (the reference code's default is raw observations).
"""

from __future__ import annotations

import dataclasses
import functools

import flax.struct
import jax
import jax.numpy as jnp
import optax

from activerl import checks
from activerl.datasets.replay_buffer import Batch
from activerl.datasets.transitions import DataSpec
from activerl.learners import checkpoint
from activerl.learners.acting import make_acting
from activerl.learners.iql import expectile_value_loss, v_target_critic_loss
from activerl.learners.networks import (
    Critic,
    GaussianActor,
    PolicyOutput,
    ValueNet,
    check_network_init,
    prepare_batch,
    soft_update,
    standardise,
)
from activerl.learners.protocol import LearnerDef, register
from activerl.learners.training import adam_step, check_config, make_train

OLD_POLICY_UPDATES = ("always", "q_improves")
# the fields only PPO steps read: an offline phase of BC alone is the same whatever they hold
PPO_FIELDS = ("k_steps", "old_policy_update", "restart_decay", "clip_ratio", "clip_decay", "lr_decay",
              "decay_steps", "entropy_weight", "advantage_omega", "normalize_advantage", "max_grad_norm")


@dataclasses.dataclass(frozen=True)
class BPPOConfig:
    # --- BPPO (defaults: the paper's and the reference code's Gym-MuJoCo settings) ---
    # BC updates before policy improvement begins (reference: 500k BC steps); `begin_finetune`
    # starts it earlier
    bc_steps: int = 500_000
    # pi_old is considered for replacement by pi every k_steps PPO updates (see the docstring)
    k_steps: int = 10
    # when a considered replacement happens: "always", or "q_improves": only if the batch's
    # Q_targ(s, mode pi(s)) beats Q_targ(s, mode pi_old(s)) on average (an offline stand-in for
    # the reference code's rule, which replaces pi_old when an online evaluation of pi improves)
    old_policy_update: str = "always"
    # with "always": each replacement of pi_old starts a new BPPO round, the clip range and the PPO
    # LR decaying afresh from clip_ratio and actor_lr (step k's decay is that of k mod k_steps);
    # False: they decay once, from the first PPO step (the reference code)
    restart_decay: bool = False
    # PPO's clip range epsilon at the first improvement step
    clip_ratio: float = 0.25
    # epsilon and the PPO LR are multiplied by these per PPO step, for decay_steps steps
    clip_decay: float = 0.96
    lr_decay: float = 0.99
    decay_steps: int = 200
    # weight c of the policy entropy bonus (reference: 0, or 0.01 on the medium datasets)
    entropy_weight: float = 0.0
    # asymmetric advantage weight: omega where A > 0, 1 - omega elsewhere (reference: 0.9; at 0.5
    # every A is halved, where the reference code skips the weight)
    advantage_omega: float = 0.9
    # standardise the advantages per batch before weighting (as the reference code)
    normalize_advantage: bool = True
    # global gradient-norm clip of the PPO step
    max_grad_norm: float = 0.5
    # expectile of the regression of V on Q: 0.5 = the mean, V^beta (see the docstring)
    value_expectile: float = 0.5
    # bounds of the policy's state-independent log-std (reference: [-5, 0])
    log_std_min: float = -5.0
    log_std_max: float = 0.0
    # --- TD learning ---
    discount: float = 0.99
    # Polyak factor of the target Q
    tau: float = 0.005
    # the policy's LR, for BC and PPO alike (the paper's 1e-4), and the Q and V LRs (reference)
    actor_lr: float = 1e-4
    critic_lr: float = 1e-4
    value_lr: float = 1e-4
    # --- Networks and data ---
    # 256x256 for the CPU; the paper used 1024x1024
    hidden_dims: tuple[int, ...] = (256, 256)
    batch_size: int = 512
    # standardise observations with the offline statistics
    normalize_obs: bool = True
    # initial weights (networks.NETWORK_INITS): "flax" (lecun-normal, zero biases) or "pytorch"
    network_init: str = "flax"

    def __post_init__(self):
        check_config(self, positive=("k_steps", "clip_decay", "lr_decay", "max_grad_norm",
                                     "batch_size", "actor_lr", "critic_lr", "value_lr"),
                     unit=("clip_decay", "lr_decay", "advantage_omega", "discount", "tau"))
        checks.in_open(self, "clip_ratio", 0.0, 1.0)
        checks.in_open(self, "value_expectile", 0.0, 1.0)
        checks.non_negative(self, "bc_steps", "decay_steps", "entropy_weight")
        checks.ordered(self, "log_std_min", "log_std_max")
        checks.one_of(self, "old_policy_update", OLD_POLICY_UPDATES)
        if self.restart_decay and self.old_policy_update != "always":
            raise ValueError(f"BPPOConfig.restart_decay: True needs old_policy_update 'always' (pi_old "
                             f"replaced every k_steps), got {self.old_policy_update!r}")
        check_network_init(self)


class BPPOState(flax.struct.PyTreeNode):
    actor: dict  # pi
    old_actor: dict  # pi_old, the iterate the PPO ratio is taken against
    critic: dict  # Q
    target_critic: dict
    value: dict  # V
    bc_opt: optax.OptState
    ppo_opt: optax.OptState
    critic_opt: optax.OptState
    value_opt: optax.OptState
    step: jax.Array  # int32: updates done so far
    ppo_start: jax.Array  # int32: the first PPO update (bc_steps, or earlier by begin_finetune)
    config: BPPOConfig = flax.struct.field(pytree_node=False)
    spec: DataSpec = flax.struct.field(pytree_node=False)


def _actor(config: BPPOConfig, spec: DataSpec) -> GaussianActor:
    return GaussianActor(config.hidden_dims, spec.act_dim, config.log_std_min, config.log_std_max,
                         config.network_init)


def _critic(config: BPPOConfig) -> Critic:
    return Critic(config.hidden_dims, init_scheme=config.network_init)


def _value(config: BPPOConfig) -> ValueNet:
    return ValueNet(config.hidden_dims, config.network_init)


def _ppo_tx(config: BPPOConfig) -> optax.GradientTransformation:
    def lr(count):  # count: PPO steps taken (the BC steps use their own optimiser)
        return config.actor_lr * config.lr_decay ** jnp.minimum(decay_step(config, count),
                                                                config.decay_steps)

    return optax.chain(optax.clip_by_global_norm(config.max_grad_norm), optax.adam(lr))


@functools.partial(jax.jit, static_argnames=("spec", "config"))
def init(key: jax.Array, spec: DataSpec, config: BPPOConfig = BPPOConfig()) -> BPPOState:
    """A fresh state. Seeds: `jax.vmap(functools.partial(init, spec=spec, config=cfg))(keys)`."""
    actor_key, critic_key, value_key = jax.random.split(key, 3)
    obs, act = jnp.zeros((1, spec.obs_dim)), jnp.zeros((1, spec.act_dim))
    actor = _actor(config, spec).init(actor_key, obs)
    critic = _critic(config).init(critic_key, obs, act)
    value = _value(config).init(value_key, obs)
    return BPPOState(
        actor=actor, old_actor=actor, critic=critic, target_critic=critic, value=value,
        bc_opt=optax.adam(config.actor_lr).init(actor), ppo_opt=_ppo_tx(config).init(actor),
        critic_opt=optax.adam(config.critic_lr).init(critic),
        value_opt=optax.adam(config.value_lr).init(value),
        step=jnp.zeros((), jnp.int32), ppo_start=jnp.full((), config.bc_steps, jnp.int32),
        config=config, spec=spec,
    )


def offline_view(config: BPPOConfig, offline_steps: int) -> BPPOConfig:
    """`config` with PPO_FIELDS at their defaults if `offline_steps` updates are BC alone (so fine-
    tuning variants share one cached offline phase), else `config`."""
    if offline_steps > config.bc_steps:
        return config
    defaults = BPPOConfig()
    return dataclasses.replace(config, **{f: getattr(defaults, f) for f in PPO_FIELDS})


def begin_finetune(state: BPPOState, total_steps: int) -> BPPOState:
    """Policy improvement starts now if BC is still running (the active phase is BPPO)."""
    if not isinstance(total_steps, int) or total_steps <= 0:
        raise ValueError(f"Expect `total_steps` to be a positive int, actually: {total_steps!r}")
    return state.replace(ppo_start=jnp.minimum(state.ppo_start, state.step))


def value_loss(params, state: BPPOState, batch: Batch) -> tuple[jax.Array, dict]:
    """IQL's value step on the one target Q (at the default expectile 0.5, half the squared error)."""
    q = _critic(state.config).apply(state.target_critic, batch.observations, batch.actions)
    return expectile_value_loss(
        params, _value(state.config), batch.observations, q, state.config.value_expectile
    )


def critic_loss(params, state: BPPOState, batch: Batch) -> tuple[jax.Array, dict]:
    """IQL's critic step, on the raw rewards: Q regresses r + gamma (1 - d) V(s')."""
    cfg = state.config
    return v_target_critic_loss(
        params, _critic(cfg), _value(cfg), state.value, batch, batch.rewards, cfg.discount
    )


def bc_loss(params, state: BPPOState, batch: Batch) -> tuple[jax.Array, dict]:
    log_prob = _actor(state.config, state.spec).apply(params, batch.observations).log_prob(batch.actions)
    loss = -log_prob.mean()
    return loss, {"actor/loss": loss, "bc/loss": loss}


def clipped_surrogate(ratio: jax.Array, advantages: jax.Array, clip: jax.Array) -> jax.Array:
    """PPO's min(rho A, clip(rho, 1 - eps, 1 + eps) A), elementwise."""
    return jnp.minimum(ratio * advantages, jnp.clip(ratio, 1.0 - clip, 1.0 + clip) * advantages)


def decay_step(config: BPPOConfig, ppo_step: jax.Array) -> jax.Array:
    """How far the clip and the LR have decayed at PPO step k (0-based): k, or with `restart_decay`
    the steps since pi_old was last replaced."""
    return ppo_step % config.k_steps if config.restart_decay else ppo_step


def clip_range(config: BPPOConfig, ppo_step: jax.Array) -> jax.Array:
    """eps_k = clip_ratio * clip_decay ** min(decay_step(k), decay_steps) at PPO step k (0-based)."""
    decayed = jnp.minimum(decay_step(config, ppo_step), config.decay_steps)
    return config.clip_ratio * config.clip_decay ** decayed


def advantages(state: BPPOState, obs: jax.Array, actions: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(weighted advantages for the surrogate [B], raw Q_targ - V [B]) at unit `actions`."""
    cfg = state.config
    q = _critic(cfg).apply(state.target_critic, obs, jnp.clip(actions, -1.0, 1.0))
    raw = q - _value(cfg).apply(state.value, obs)
    adv = (raw - raw.mean()) / (raw.std() + 1e-8) if cfg.normalize_advantage else raw
    return jnp.where(adv > 0, cfg.advantage_omega, 1.0 - cfg.advantage_omega) * adv, raw


def policy_gain(state: BPPOState, obs: jax.Array) -> jax.Array:
    """Mean over `obs` of Q_targ(s, mode pi(s)) - Q_targ(s, mode pi_old(s)): the `q_improves` rule's
    paired estimate of whether pi beats pi_old (one-step, under the behaviour policy's Q)."""
    actor, critic = _actor(state.config, state.spec), _critic(state.config)
    q = [critic.apply(state.target_critic, obs, actor.apply(params, obs).mode())
         for params in (state.actor, state.old_actor)]
    return (q[0] - q[1]).mean()


def ppo_loss(params, state: BPPOState, batch: Batch, key: jax.Array) -> tuple[jax.Array, dict]:
    """The PPO loss of pi = `params` against `state.old_actor`, at actions drawn from pi_old."""
    cfg, actor = state.config, _actor(state.config, state.spec)
    old = actor.apply(state.old_actor, batch.observations)
    actions, old_log_prob = old.sample_and_log_prob(key)  # unclipped Gaussian samples
    adv, raw = advantages(state, batch.observations, actions)
    new = actor.apply(params, batch.observations)
    ratio = jnp.exp(new.log_prob(actions) - old_log_prob)
    clip = clip_range(cfg, state.step - state.ppo_start)
    entropy = jnp.sum(new.log_std + 0.5 * jnp.log(2.0 * jnp.pi * jnp.e))  # state-independent sigma
    loss = -(clipped_surrogate(ratio, jax.lax.stop_gradient(adv), clip).mean() + cfg.entropy_weight * entropy)
    return loss, {"actor/loss": loss, "ppo/loss": loss, "ppo/ratio": ratio.mean(),
                  "ppo/clip_fraction": (jnp.abs(ratio - 1.0) > clip).mean(), "ppo/clip": clip,
                  "ppo/entropy": entropy, "ppo/advantage": raw.mean()}


_BC_KEYS = ("bc/loss",)
_PPO_KEYS = ("ppo/loss", "ppo/ratio", "ppo/clip_fraction", "ppo/clip", "ppo/entropy", "ppo/advantage",
             "ppo/renewed")


def _zeros(keys: tuple[str, ...]) -> dict:
    return {k: jnp.zeros(()) for k in keys}


@jax.jit
def update(state: BPPOState, batch: Batch, key: jax.Array) -> tuple[BPPOState, dict]:
    """One value, critic and actor (BC or PPO) step from the same state; target update.

    `bc/*` metrics are 0 on PPO steps and `ppo/*` on BC steps; `bc/updated` and `ppo/updated`
    flag the steps each ran, so `training.mean_metrics` averages each over its own steps."""
    cfg = state.config
    batch = prepare_batch(state.spec, batch, cfg.normalize_obs)

    # --- Value and critic (both phases) ---
    (_, value_info), value_grads = jax.value_and_grad(value_loss, has_aux=True)(state.value, state, batch)
    (_, critic_info), critic_grads = jax.value_and_grad(critic_loss, has_aux=True)(state.critic, state, batch)

    # --- Actor: BC, then PPO against pi_old ---
    def bc_step(state):
        (_, info), grads = jax.value_and_grad(bc_loss, has_aux=True)(state.actor, state, batch)
        actor, bc_opt = adam_step(optax.adam(cfg.actor_lr), state.actor, state.bc_opt, grads)
        info = {**info, **_zeros(_PPO_KEYS), "bc/updated": jnp.ones(()), "ppo/updated": jnp.zeros(())}
        return state.replace(actor=actor, bc_opt=bc_opt), info

    def ppo_step(state):
        k = state.step - state.ppo_start
        renew = k % cfg.k_steps == 0
        if cfg.old_policy_update == "q_improves":  # pi_old at the first PPO step is pi_beta, always
            renew = renew & ((k == 0) | (policy_gain(state, batch.observations) > 0.0))
        old_actor = jax.tree_util.tree_map(lambda p, o: jnp.where(renew, p, o), state.actor, state.old_actor)
        state = state.replace(old_actor=old_actor)
        (_, info), grads = jax.value_and_grad(ppo_loss, has_aux=True)(state.actor, state, batch, key)
        actor, ppo_opt = adam_step(_ppo_tx(cfg), state.actor, state.ppo_opt, grads)
        info = {**info, **_zeros(_BC_KEYS), "bc/updated": jnp.zeros(()), "ppo/updated": jnp.ones(()),
                "ppo/renewed": renew.astype(jnp.float32)}
        return state.replace(actor=actor, ppo_opt=ppo_opt), info

    new, actor_info = jax.lax.cond(state.step < state.ppo_start, bc_step, ppo_step, state)

    # --- Apply the value and critic steps ---
    value, value_opt = adam_step(optax.adam(cfg.value_lr), state.value, state.value_opt, value_grads)
    critic, critic_opt = adam_step(optax.adam(cfg.critic_lr), state.critic, state.critic_opt, critic_grads)
    new = new.replace(value=value, value_opt=value_opt, critic=critic, critic_opt=critic_opt,
                      target_critic=soft_update(state.target_critic, critic, cfg.tau), step=state.step + 1)
    return new, {**value_info, **critic_info, **actor_info}


def policy(state: BPPOState, obs: jax.Array) -> PolicyOutput:
    return _actor(state.config, state.spec).apply(
        state.actor, standardise(state.spec, obs, state.config.normalize_obs))


train = make_train(update)
act, sample_actions, exploration_action = make_acting(policy)

DEFINITION = register(LearnerDef(
    name="bppo", config_cls=BPPOConfig, init=init, update=update, train=train, act=act,
    sample_actions=sample_actions, exploration_action=exploration_action,
    begin_finetune=begin_finetune, save=checkpoint.save, load=checkpoint.load, stochastic=True,
    offline_view=offline_view,
))
