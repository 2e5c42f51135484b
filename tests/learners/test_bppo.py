"""BPPO beyond the shared contract: the surrogate by hand, zero advantages, the Q/V fit, the phase
switch (by `bc_steps` and by `begin_finetune`), seeds, config errors, and improvement over BC."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from activerl.datasets.replay_buffer import Batch, sample_batch
from activerl.datasets.transitions import Transitions
from activerl.learners import bppo, get_learner
from activerl.learners.networks import prepare_batch

from .contract import HIGH, LOW, leaves_close, leaves_equal, make_dataset, make_problem, tiny_config

# One config and one train length for every test, so `train` and `update` compile once; a test
# that needs another phase boundary sets the state's `ppo_start` (a traced field).
CFG = tiny_config("bppo", bc_steps=3, k_steps=2)
N_STEPS = 5


def _train(state, buffer, n_calls: int, key):
    """n_calls x N_STEPS updates; the metrics of the last call."""
    for _ in range(n_calls):
        key, k = jax.random.split(key)
        state, metrics = bppo.train(state, buffer, N_STEPS, k)
    return state, metrics


def _unit(actions) -> np.ndarray:
    return (np.asarray(actions) - LOW) / (HIGH - LOW) * 2.0 - 1.0


def _zero(tree):
    return jax.tree_util.tree_map(jnp.zeros_like, tree)


def test_clipped_surrogate_matches_a_hand_computation():
    ratio = jnp.array([0.5, 1.0, 1.5, 0.7, 1.3])
    adv = jnp.array([1.0, -2.0, 2.0, -1.0, -1.0])
    # min(r A, clip(r, 0.75, 1.25) A): 0.5 < 0.75; -2 = -2; 3 > 2.5; -0.7 > -0.75; -1.3 < -1.25
    np.testing.assert_allclose(bppo.clipped_surrogate(ratio, adv, 0.25), [0.5, -2.0, 2.5, -0.75, -1.3],
                               rtol=1e-6)


def test_ppo_loss_at_pi_old_is_the_weighted_normalised_advantage():
    """With pi == pi_old the ratio is 1, so the loss is -mean(w(A) A) with A standardised."""
    t = make_dataset()
    spec, buffer = make_problem(t)
    cfg = CFG
    state = bppo.init(jax.random.PRNGKey(0), spec, cfg).replace(ppo_start=jnp.zeros((), jnp.int32))
    batch = prepare_batch(spec, sample_batch(buffer, jax.random.PRNGKey(1), cfg.batch_size), True)
    key = jax.random.PRNGKey(2)
    loss, info = jax.jit(bppo.ppo_loss)(state.actor, state, batch, key)

    @jax.jit
    def raw_advantages(state, batch):  # Q_targ - V at pi_old's samples, drawn with the same key
        actions, _ = bppo._actor(cfg, spec).apply(state.actor, batch.observations).sample_and_log_prob(key)
        q = bppo._critic(cfg).apply(state.target_critic, batch.observations, jnp.clip(actions, -1, 1))
        return q - bppo._value(cfg).apply(state.value, batch.observations)

    raw = np.asarray(raw_advantages(state, batch), np.float64)
    a = (raw - raw.mean()) / raw.std()
    expected = -np.mean(np.where(a > 0, 0.9, 0.1) * a)
    np.testing.assert_allclose(float(loss), expected, rtol=1e-4)
    assert float(info["ppo/ratio"]) == pytest.approx(1.0) and float(info["ppo/clip_fraction"]) == 0.0
    assert float(info["ppo/clip"]) == pytest.approx(0.25)


def test_zero_advantages_leave_the_policy_where_it_is():
    """Q = V = 0 and rewards 0 keep every advantage 0 (Q's target and V's stay 0), so 30 PPO steps,
    pi_old renewed every 2, must not move the policy; with the initial (nonzero) Q and V they do."""
    t = dataclasses.replace(make_dataset(), rewards=np.zeros(64, np.float32))
    spec, buffer = make_problem(t)
    state = bppo.init(jax.random.PRNGKey(0), spec, CFG).replace(ppo_start=jnp.zeros((), jnp.int32))
    flat = state.replace(critic=_zero(state.critic), target_critic=_zero(state.critic),
                         value=_zero(state.value))
    trained, metrics = _train(flat, buffer, 6, jax.random.PRNGKey(1))
    assert np.all(np.asarray(metrics["ppo/updated"]) == 1.0)
    assert leaves_equal(trained.actor, flat.actor), "the policy moved with all advantages 0"
    assert leaves_equal(trained.value, flat.value) and leaves_equal(trained.critic, flat.critic)

    moved, _ = _train(state, buffer, 6, jax.random.PRNGKey(1))
    assert not leaves_close(moved.actor, state.actor), "a PPO step with nonzero advantages did nothing"


def _full_losses(state, t: Transitions) -> tuple[float, float]:
    """The critic's and the value's losses on every transition."""
    batch = Batch(observations=t.observations, actions=t.actions, rewards=t.rewards,
                  next_observations=t.next_observations, terminals=t.terminals.astype(np.float32))
    batch = prepare_batch(state.spec, batch, state.config.normalize_obs)
    critic, _ = bppo.critic_loss(state.critic, state, batch)
    value, _ = bppo.value_loss(state.value, state, batch)
    return float(critic), float(value)


def test_value_and_q_fitting_reduce_their_losses():
    t = make_dataset()
    spec, buffer = make_problem(t)
    state = bppo.init(jax.random.PRNGKey(0), spec, CFG)
    critic0, value0 = _full_losses(state, t)
    state, _ = _train(state, buffer, 80, jax.random.PRNGKey(1))  # 400 updates
    critic1, value1 = _full_losses(state, t)
    assert critic1 < 0.2 * critic0, (critic0, critic1)
    assert value1 < 0.2 * value0, (value0, value1)


def test_phase_switch_is_deterministic_and_train_equals_updates():
    t = make_dataset()
    spec, buffer = make_problem(t)
    cfg = CFG
    state = bppo.init(jax.random.PRNGKey(0), spec, cfg)
    trained, metrics = bppo.train(state, buffer, N_STEPS, jax.random.PRNGKey(5))
    np.testing.assert_array_equal(metrics["bc/updated"], [1, 1, 1, 0, 0])
    np.testing.assert_array_equal(metrics["ppo/updated"], [0, 0, 0, 1, 1])
    np.testing.assert_allclose(metrics["ppo/clip"], [0, 0, 0, 0.25, 0.25 * 0.96], rtol=1e-6)
    manual = state
    for step_key in jax.random.split(jax.random.PRNGKey(5), N_STEPS):
        batch_key, update_key = jax.random.split(step_key)
        manual, _ = bppo.update(manual, sample_batch(buffer, batch_key, cfg.batch_size), update_key)
    assert leaves_close(trained, manual), "train(n) differs from n updates across the phase switch"
    again, _ = bppo.train(bppo.init(jax.random.PRNGKey(0), spec, cfg), buffer, N_STEPS, jax.random.PRNGKey(5))
    assert leaves_equal(again, trained), "same seed, different parameters"
    other, _ = bppo.train(bppo.init(jax.random.PRNGKey(0), spec, cfg), buffer, N_STEPS, jax.random.PRNGKey(6))
    assert not leaves_close(other.actor, trained.actor), "another train key gave the same policy"


def test_begin_finetune_starts_policy_improvement():
    t = make_dataset()
    spec, buffer = make_problem(t)
    state = bppo.init(jax.random.PRNGKey(0), spec, CFG)
    batch = sample_batch(buffer, jax.random.PRNGKey(1), CFG.batch_size)
    state, _ = bppo.update(state, batch, jax.random.PRNGKey(2))
    state = get_learner("bppo").begin_finetune(state, 100)  # at step 1, before bc_steps = 3
    assert int(state.ppo_start) == 1
    state, metrics = bppo.train(state, buffer, N_STEPS, jax.random.PRNGKey(2))
    assert np.all(np.asarray(metrics["ppo/updated"]) == 1.0)
    assert int(bppo.begin_finetune(state, 100).ppo_start) == 1, "a later begin_finetune moved it"
    with pytest.raises(ValueError, match="total_steps"):
        bppo.begin_finetune(state, 0)


@pytest.mark.parametrize("field,value", [
    ("clip_ratio", 0.0), ("clip_ratio", 1.0), ("clip_decay", 0.0), ("clip_decay", 1.5), ("lr_decay", 0.0),
    ("k_steps", 0), ("bc_steps", -1), ("decay_steps", -1), ("entropy_weight", -0.01),
    ("advantage_omega", 1.2), ("value_expectile", 1.0), ("max_grad_norm", 0.0), ("log_std_min", 0.0),
    ("discount", 1.5), ("actor_lr", 0.0), ("hidden_dims", ()), ("network_init", "orthogonal"),
])
def test_bad_config_values_name_the_field(field, value):
    with pytest.raises(ValueError, match=f"BPPOConfig.{field}"):
        bppo.BPPOConfig(**{field: value})


def test_ppo_improves_on_bc_in_a_one_step_problem():
    """Uniform actions, r = -|a - c|^2, every step terminal: BC learns the data's mean action (0),
    0.88 from c; PPO on the fitted Q moves the policy towards c (to 0.35 from c in this run)."""
    # the contract's states (so the same static spec and no new compile), new actions and rewards
    c, unit = np.array([0.6, -0.6], np.float32), np.random.default_rng(0).uniform(-1.0, 1.0, (64, 2))
    actions = (LOW + (unit + 1.0) * 0.5 * (HIGH - LOW)).astype(np.float32)
    rewards = -((unit - c) ** 2).sum(1).astype(np.float32)
    t = dataclasses.replace(make_dataset(), actions=actions, rewards=rewards, terminals=np.ones(64, bool))
    obs = t.observations
    spec, buffer = make_problem(t)
    state = bppo.init(jax.random.PRNGKey(0), spec, CFG).replace(ppo_start=jnp.full((), 500, jnp.int32))

    def distance(state) -> float:  # mean over the states of |pi(s) - c|
        return float(np.linalg.norm(_unit(bppo.act(state, obs)) - c, axis=1).mean())

    state, _ = _train(state, buffer, 100, jax.random.PRNGKey(1))  # 500 BC updates
    bc_distance = distance(state)
    state, _ = _train(state, buffer, 30, jax.random.PRNGKey(2))  # 150 PPO updates
    assert bc_distance > 0.7, "BC should sit near the data's mean action"
    assert distance(state) < 0.6 * bc_distance, (bc_distance, distance(state))


def test_q_improves_keeps_pi_old_unless_pi_scores_higher_under_q():
    """`old_policy_update = "q_improves"`: at a renewal step pi_old becomes pi only where
    `policy_gain` (Q_targ at pi's mode against pi_old's, same states) is positive; "always" renews
    regardless. Shown on the one-step problem, with pi_old the PPO-improved policy and pi the BC one."""
    c, unit = np.array([0.6, -0.6], np.float32), np.random.default_rng(0).uniform(-1.0, 1.0, (64, 2))
    actions = (LOW + (unit + 1.0) * 0.5 * (HIGH - LOW)).astype(np.float32)
    rewards = -((unit - c) ** 2).sum(1).astype(np.float32)
    t = dataclasses.replace(make_dataset(), actions=actions, rewards=rewards, terminals=np.ones(64, bool))
    spec, buffer = make_problem(t)
    state = bppo.init(jax.random.PRNGKey(0), spec, CFG).replace(ppo_start=jnp.full((), 500, jnp.int32))
    bc, _ = _train(state, buffer, 100, jax.random.PRNGKey(1))  # 500 BC updates, Q fitted beside
    improved, _ = _train(bc, buffer, 30, jax.random.PRNGKey(2))  # 150 PPO updates
    obs = jnp.asarray(t.observations)
    gain = float(bppo.policy_gain(improved.replace(old_actor=bc.actor), obs))
    assert gain > 0.0, "the PPO-improved policy should score higher under Q than BC"
    # pi = BC, pi_old = improved, at a renewal step (k = 2 = k_steps) of each rule
    worse = improved.replace(actor=bc.actor, old_actor=improved.actor,
                             ppo_start=improved.step - 2 * CFG.k_steps)
    batch = sample_batch(buffer, jax.random.PRNGKey(3), CFG.batch_size)
    for rule, renews in (("q_improves", False), ("always", True)):
        s = worse.replace(config=dataclasses.replace(CFG, old_policy_update=rule))
        after, info = bppo.update(s, batch, jax.random.PRNGKey(4))
        assert float(info["ppo/renewed"]) == float(renews), rule
        kept = leaves_equal(after.old_actor, improved.actor)
        assert kept != renews, f"{rule}: pi_old {'kept' if kept else 'replaced'}"
    with pytest.raises(ValueError, match="BPPOConfig.old_policy_update"):
        bppo.BPPOConfig(old_policy_update="sometimes")


def test_restart_decay_starts_each_round_of_pi_old_afresh():
    """`restart_decay`: the clip range (and the PPO LR, by the same step) decay from their start
    again at every replacement of pi_old; without it they decay once from the first PPO step."""
    once = bppo.BPPOConfig(k_steps=100, decay_steps=50)
    rounds = dataclasses.replace(once, restart_decay=True)
    steps = jnp.array([0, 49, 99, 100, 149, 250])
    decayed = {rounds: [0, 49, 50, 0, 49, 50], once: [0, 49, 50, 50, 50, 50]}
    for cfg, k in decayed.items():
        np.testing.assert_allclose(bppo.clip_range(cfg, steps), 0.25 * 0.96 ** np.array(k), rtol=1e-5)
    with pytest.raises(ValueError, match="BPPOConfig.restart_decay"):
        dataclasses.replace(once, restart_decay=True, old_policy_update="q_improves")
