import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from activerl.learners import td3bc
from activerl.learners.networks import first_member
from activerl.learners.td3bc import TD3BCConfig, bc_alpha, begin_finetune, finetune_progress

from .contract import make_dataset, make_problem, tiny_config


def test_bc_alpha_grows_smoothly_from_alpha_to_factor_times_alpha():
    cfg = TD3BCConfig()
    assert float(bc_alpha(cfg, 0.0)) == pytest.approx(2.5)
    assert float(bc_alpha(cfg, 1.0)) == pytest.approx(12.5)
    assert float(bc_alpha(cfg, 0.5)) == pytest.approx(2.5 * np.sqrt(5.0))  # exponential, not linear
    assert float(bc_alpha(cfg, -1.0)) == pytest.approx(2.5)  # clipped below
    assert float(bc_alpha(cfg, 3.0)) == pytest.approx(12.5)  # and above
    values = np.asarray(bc_alpha(cfg, jnp.linspace(0.0, 1.0, 101)))
    assert np.all(np.diff(values) > 0)
    # The BC term's relative weight (1 / alpha) falls by exactly the factor.
    assert values[0] / values[-1] == pytest.approx(1.0 / cfg.finetune_alpha_factor)
    assert float(bc_alpha(TD3BCConfig(alpha=1.0, finetune_alpha_factor=2.0), 1.0)) == pytest.approx(2.0)


def test_schedule_follows_the_steps_after_begin_finetune():
    t = make_dataset()
    spec, _ = make_problem(t)
    state = td3bc.init(jax.random.PRNGKey(0), spec, tiny_config("td3bc"))
    state = state.replace(step=jnp.asarray(1000, jnp.int32))
    assert float(finetune_progress(state)) == 0.0  # offline: alpha stays alpha0
    total = 8 * 25_000  # the paper: 8 epochs of 25k updates
    state = begin_finetune(state, total)
    checkpoints = [(0, 0.0), (1_250, 1_250 / total), (total // 2, 0.5), (total, 1.0), (2 * total, 1.0)]
    for elapsed, expected in checkpoints:
        progress = float(finetune_progress(state.replace(step=state.step + elapsed)))
        assert progress == pytest.approx(expected)
    # The reference code's bug reached the cap after ~1,250 updates; here alpha is barely moved.
    early = float(bc_alpha(state.config, finetune_progress(state.replace(step=state.step + 1_250))))
    assert early < 2.5 * 1.02
    with pytest.raises(ValueError, match="total_steps"):
        begin_finetune(state, 0)


def test_update_uses_the_scheduled_alpha():
    t = make_dataset()
    spec, buffer = make_problem(t)
    state = td3bc.init(jax.random.PRNGKey(0), spec, tiny_config("td3bc"))
    state = begin_finetune(state, 4)
    state = state.replace(step=state.step + 2)  # an actor step, halfway through the schedule
    _, metrics = td3bc.train(state, buffer, 3, jax.random.PRNGKey(1))
    assert float(metrics["actor/alpha"][0]) == pytest.approx(2.5 * np.sqrt(5.0), rel=1e-5)
    assert float(metrics["actor/updated"][1]) == 0.0
    assert float(metrics["actor/alpha"][2]) == pytest.approx(12.5, rel=1e-5)


def test_mean_metrics_averages_the_delayed_actor_over_its_own_steps():
    from activerl.learners.training import mean_metrics

    t = make_dataset()
    spec, buffer = make_problem(t)
    state = td3bc.init(jax.random.PRNGKey(0), spec, tiny_config("td3bc"))
    _, metrics = td3bc.train(state, buffer, 6, jax.random.PRNGKey(1))
    summary = mean_metrics(metrics)
    assert summary["actor/alpha"] == pytest.approx(2.5)  # a plain mean would read 1.25
    assert summary["actor/updated"] == pytest.approx(0.5)
    assert summary["critic/loss"] == pytest.approx(float(np.mean(metrics["critic/loss"])))
    assert np.isnan(mean_metrics({"actor/loss": np.zeros(3), "actor/updated": np.zeros(3)})["actor/loss"])


def _actor_batch():
    from activerl.datasets.replay_buffer import sample_batch

    spec, buffer = make_problem(make_dataset())
    state = td3bc.init(jax.random.PRNGKey(0), spec, tiny_config("td3bc"))
    state, _ = td3bc.train(state, buffer, 4, jax.random.PRNGKey(1))  # critics that are not at init
    return state, sample_batch(buffer, jax.random.PRNGKey(2), 32)


def _q1(state, batch, pi):
    return td3bc._first_critic(state.config).apply(first_member(state.critic), batch.observations, pi)


def test_first_critic_alone_is_the_ensembles_first_member():
    """The actor loss evaluates Q1 alone (issue 49: the second member's products were wasted);
    it is the ensemble's first output, and its gradient the ensemble's through output 0."""
    state, batch = _actor_batch()
    pi = td3bc._actor(state.config, state.spec).apply(state.actor, batch.observations).mean
    both = td3bc._critic(state.config).apply(state.critic, batch.observations, pi)
    np.testing.assert_allclose(_q1(state, batch, pi), both[0], rtol=1e-6, atol=1e-6)
    assert not np.allclose(both[0], both[1])  # the members differ: slicing the wrong one would show

    actor = td3bc._actor(state.config, state.spec)

    def via(q_fn):
        return jax.grad(lambda p: q_fn(actor.apply(p, batch.observations).mean).mean())(state.actor)

    g_alone = via(lambda a: _q1(state, batch, a))
    g_both = via(lambda a: td3bc._critic(state.config).apply(state.critic, batch.observations, a)[0])
    for a, b in zip(jax.tree_util.tree_leaves(g_alone), jax.tree_util.tree_leaves(g_both), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-7)


def _td3bc_actor_loss_before_bc_weight(params, state, batch):
    """The actor loss as it was before `bc_weight` existed (pinned here for bit-identity)."""
    pi = td3bc._actor(state.config, state.spec).apply(params, batch.observations).mean
    q = _q1(state, batch, pi)
    lmbda = jax.lax.stop_gradient(td3bc.bc_alpha(state.config, td3bc.finetune_progress(state))
                                  / jnp.abs(q).mean())
    return -lmbda * q.mean() + ((pi - batch.actions) ** 2).mean()


def _pure_q_actor_loss(params, state, batch):
    pi = td3bc._actor(state.config, state.spec).apply(params, batch.observations).mean
    q = _q1(state, batch, pi)
    return -jax.lax.stop_gradient(td3bc.bc_alpha(state.config, 0.0) / jnp.abs(q).mean()) * q.mean()


def _loss_and_grads(fn, state, batch):
    return jax.value_and_grad(fn, has_aux=fn is td3bc.actor_loss)(state.actor, state, batch)


def test_bc_weight_one_is_bit_identical_to_td3bc():
    state, batch = _actor_batch()
    assert state.config.bc_weight == 1.0  # the default
    (loss, _), grads = _loss_and_grads(td3bc.actor_loss, state, batch)
    ref_loss, ref_grads = _loss_and_grads(_td3bc_actor_loss_before_bc_weight, state, batch)
    assert np.array_equal(loss, ref_loss)
    for a, b in zip(jax.tree_util.tree_leaves(grads), jax.tree_util.tree_leaves(ref_grads), strict=True):
        assert np.array_equal(a, b)


def test_bc_weight_zero_leaves_only_the_q_term():
    state, batch = _actor_batch()
    state = state.replace(config=dataclasses.replace(state.config, bc_weight=0.0))
    (loss, info), grads = _loss_and_grads(td3bc.actor_loss, state, batch)
    ref_loss, ref_grads = _loss_and_grads(_pure_q_actor_loss, state, batch)
    assert float(info["actor/bc_mse"]) > 0 and np.array_equal(loss, ref_loss)
    for a, b in zip(jax.tree_util.tree_leaves(grads), jax.tree_util.tree_leaves(ref_grads), strict=True):
        assert np.array_equal(a, b)
    # TD3: the dataset's actions no longer pull the actor
    other = batch.replace(actions=-batch.actions)
    _, other_grads = _loss_and_grads(td3bc.actor_loss, state, other)
    for a, b in zip(jax.tree_util.tree_leaves(grads), jax.tree_util.tree_leaves(other_grads), strict=True):
        assert np.array_equal(a, b)


def test_negative_bc_weight_is_rejected():
    with pytest.raises(ValueError, match="bc_weight"):
        TD3BCConfig(bc_weight=-0.5)


def test_critic_layer_norm_bounds_the_critic_against_input_scale():
    t = make_dataset()
    spec, buffer = make_problem(t)
    plain = td3bc.init(jax.random.PRNGKey(0), spec, tiny_config("td3bc"))
    normed = td3bc.init(jax.random.PRNGKey(0), spec, tiny_config("td3bc", critic_layer_norm=True))

    def layer_norm_leaves(params):
        return [x for path, x in jax.tree_util.tree_leaves_with_path(params) if "LayerNorm" in str(path)]

    # the default keeps the parameter tree of every checkpoint written before the option
    assert not layer_norm_leaves(plain.critic)
    # scale and bias of 2 hidden layers, each with the member axis first
    assert len(layer_norm_leaves(normed.critic)) == 4
    assert all(x.shape[0] == 2 for x in layer_norm_leaves(normed.critic))
    obs, act = jnp.asarray(t.observations[:64]), jnp.asarray(t.actions[:64])

    def q(state, scale):
        return np.asarray(td3bc._critic(state.config).apply(state.critic, scale * obs, act))

    # far outside the data, a plain ReLU critic grows with its input; a LayerNorm one cannot
    assert np.abs(q(plain, 1000.0)).max() > 100 * np.abs(q(plain, 1.0)).max()
    assert np.abs(q(normed, 1000.0)).max() < 2 * np.abs(q(normed, 1.0)).max() + 1.0
    state, metrics = td3bc.train(normed, buffer, 20, jax.random.PRNGKey(1))
    assert np.isfinite(np.asarray(metrics["critic/loss"])).all()


def test_vmapped_seeds_keep_the_delayed_actor_a_cond():
    """Under a plain vmap the actor's cond on a batched step counter becomes a select (the actor
    computed on every step); `vmap_seeds` shares the counter, so the compiled loop keeps a cond."""
    import functools

    from activerl.learners.training import vmap_seeds

    t = make_dataset()
    spec, buffer = make_problem(t)
    cfg = tiny_config("td3bc")
    init = functools.partial(td3bc.init, spec=spec, config=cfg)
    states = jax.vmap(init)(jax.random.split(jax.random.PRNGKey(0), 2))
    keys = jax.random.split(jax.random.PRNGKey(1), 2)

    def train(s, k):
        return td3bc.train(s, buffer, 4, k)

    def conds(fn):
        return str(jax.make_jaxpr(fn)(states, keys)).count(" cond[")

    assert conds(vmap_seeds(train)) >= 1
    assert conds(jax.vmap(train)) == 0
