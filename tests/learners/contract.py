"""The contract every registered learner must pass (after d3rlpy's shared `algo_tester`).

`check_learner(name, tmp_path)` runs on a tiny problem (obs 3, act 2, 64 transitions, 32x32
networks) so each learner compiles in seconds. It checks shapes and bounds, finite metrics
and `step + 1`, `train(n)` == n `update`s with the same keys, determinism in the key,
save/load (and resuming after it), vmapped seeds == separate runs, and that the learner's
main loss falls on data it can fit.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from activerl.datasets.replay_buffer import ReplayBuffer, sample_batch
from activerl.datasets.transitions import DataSpec, Transitions
from activerl.learners import get_learner
from activerl.learners.training import vmap_seeds

OBS_DIM, ACT_DIM, N = 3, 2, 64
# Asymmetric bounds, so a learner that forgets to scale from unit actions fails the bounds check.
LOW, HIGH = -0.5, 2.0
N_STEPS = 3  # one compiled train length reused everywhere

# The loss that must fall (at least halve over 300 updates) when the data is a smooth
# function of the state; learners not listed use critic/loss, else actor/loss.
FALLING = {"td3bc": "critic/loss", "iql": "critic/loss", "cql": "critic/loss", "bc": "actor/loss",
           "sac": "critic/loss"}
# CQL's logsumexp estimate with fewer sampled actions keeps its compile short.
TINY = {"cql": dict(cql_n_actions=4)}


def tiny_config(name: str, **overrides):
    """32x32 networks, batch 16, every learning rate 1e-3 (so 300 updates show learning)."""
    cls = get_learner(name).config_cls
    rates = {f.name: 1e-3 for f in dataclasses.fields(cls) if f.name == "lr" or f.name.endswith("_lr")}
    return cls(**{"hidden_dims": (32, 32), "batch_size": 16, **rates, **TINY.get(name, {}), **overrides})


def make_dataset(seed: int = 0, constant_action: np.ndarray | None = None) -> Transitions:
    """Actions and rewards are smooth functions of the state, so every loss can be fitted."""
    rng = np.random.default_rng(seed)
    obs = rng.normal(size=(N, OBS_DIM)).astype(np.float32) * 2.0 + 1.0
    unit = np.tanh(obs @ rng.normal(size=(OBS_DIM, ACT_DIM)) * 0.5)
    actions = LOW + (unit + 1.0) * 0.5 * (HIGH - LOW)
    if constant_action is not None:
        actions = np.broadcast_to(constant_action, actions.shape)
    return Transitions(
        observations=obs,
        actions=actions.astype(np.float32),
        rewards=np.sin(obs[:, 0]).astype(np.float32),
        next_observations=(obs + 0.1 * rng.normal(size=obs.shape)).astype(np.float32),
        terminals=rng.random(N) < 0.1,
        timeouts=np.zeros(N, bool),
        episode_ids=np.zeros(N, np.int64),
    )


def make_problem(t: Transitions):
    spec = DataSpec.from_transitions(t, action_low=LOW, action_high=HIGH)
    return spec, ReplayBuffer.from_transitions(t, extra_capacity=16).arrays()


def leaves_close(a, b, rtol=1e-5, atol=1e-6) -> bool:
    return all(np.allclose(x, y, rtol=rtol, atol=atol)
               for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b), strict=True))


def leaves_equal(a, b) -> bool:
    return all(np.array_equal(x, y)
               for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b), strict=True))


def check_learner(name: str, tmp_path) -> None:
    defn = get_learner(name)
    cfg = tiny_config(name)
    t = make_dataset()
    spec, buffer = make_problem(t)
    key = jax.random.PRNGKey(0)
    obs = jnp.asarray(t.observations[:5])

    # --- Config errors name the field ---
    with pytest.raises(ValueError, match="batch_size"):
        dataclasses.replace(cfg, batch_size=0)

    # --- Shapes and bounds ---
    state = defn.init(key, spec, cfg)
    a = defn.act(state, obs)
    assert a.shape == (5, ACT_DIM)
    samples = defn.sample_actions(state, obs, 7, jax.random.PRNGKey(1), 0.3)
    assert samples.shape == (5, 7, ACT_DIM)
    explore = defn.exploration_action(state, obs, jax.random.PRNGKey(2))
    assert explore.shape == (5, ACT_DIM)
    for x in (a, samples, explore, defn.act(state, obs, jax.random.PRNGKey(3), deterministic=False)):
        assert np.all(np.asarray(x) >= LOW) and np.all(np.asarray(x) <= HIGH)
    assert not np.allclose(samples[:, 0], samples[:, 1]), "candidates must differ"
    if not defn.stochastic:  # pi(s) + 0 * noise is pi(s)
        np.testing.assert_allclose(defn.sample_actions(state, obs, 7, key, 0.0)[:, 3], a, atol=1e-6)
    with pytest.raises(ValueError, match="key"):
        defn.act(state, obs, deterministic=False)
    with pytest.raises(ValueError, match="observations of shape"):
        defn.act(state, obs[:, :2])

    # --- One update: finite float metrics, step + 1 ---
    batch = sample_batch(buffer, key, cfg.batch_size)
    new_state, metrics = defn.update(state, batch, jax.random.PRNGKey(4))
    assert int(new_state.step) == int(state.step) + 1
    assert metrics and all(np.ndim(v) == 0 and np.isfinite(float(v)) for v in metrics.values()), metrics
    assert not leaves_close(new_state, state), "an update must change the parameters"

    # --- train(n) equals n updates with the documented keys ---
    trained, stacked = defn.train(state, buffer, N_STEPS, jax.random.PRNGKey(5))
    assert int(trained.step) == N_STEPS
    assert all(np.shape(v) == (N_STEPS,) for v in stacked.values())
    manual = state
    for step_key in jax.random.split(jax.random.PRNGKey(5), N_STEPS):
        batch_key, update_key = jax.random.split(step_key)
        manual, _ = defn.update(manual, sample_batch(buffer, batch_key, cfg.batch_size), update_key)
    assert leaves_close(trained, manual), "train(n) differs from n updates"

    # --- Determinism in the key ---
    again, _ = defn.train(defn.init(key, spec, cfg), buffer, N_STEPS, jax.random.PRNGKey(5))
    assert leaves_equal(again, trained), "same keys, different result"
    other, _ = defn.train(defn.init(jax.random.PRNGKey(9), spec, cfg), buffer, N_STEPS, jax.random.PRNGKey(5))
    assert not leaves_close(other, trained), "another init key gave the same parameters"

    # --- Save / load: same actions, and resuming equals not stopping ---
    path = tmp_path / f"{name}.ckpt"
    defn.save(trained, path)
    loaded = defn.load(path)
    assert loaded.config == cfg and loaded.spec == spec
    np.testing.assert_array_equal(defn.act(loaded, obs), defn.act(trained, obs))
    assert leaves_equal(loaded, trained)
    resumed, _ = defn.train(loaded, buffer, N_STEPS, jax.random.PRNGKey(6))
    straight, _ = defn.train(trained, buffer, N_STEPS, jax.random.PRNGKey(6))
    assert leaves_equal(resumed, straight), "resuming from a checkpoint changed the result"

    # --- Vectorised seeds equal separate runs ---
    init_keys = jax.random.split(jax.random.PRNGKey(11), 2)
    train_keys = jax.random.split(jax.random.PRNGKey(12), 2)
    states = jax.vmap(functools.partial(defn.init, spec=spec, config=cfg))(init_keys)
    states, vmetrics = jax.jit(jax.vmap(lambda s, k: defn.train(s, buffer, N_STEPS, k)))(states, train_keys)
    assert all(np.shape(v) == (2, N_STEPS) for v in vmetrics.values())
    for i in range(2):
        single, _ = defn.train(defn.init(init_keys[i], spec, cfg), buffer, N_STEPS, train_keys[i])
        assert leaves_close(jax.tree_util.tree_map(lambda x, i=i: x[i], states), single), f"seed {i}"
    # the same seeds with their step counters shared (training.vmap_seeds): the same result
    shared, smetrics = vmap_seeds(lambda s, k: defn.train(s, buffer, N_STEPS, k))(
        jax.vmap(functools.partial(defn.init, spec=spec, config=cfg))(init_keys), train_keys)
    assert leaves_close(shared, states) and np.shape(shared.step) == (2,)
    assert all(np.allclose(smetrics[k], vmetrics[k], rtol=1e-4, atol=1e-6) for k in vmetrics)
    defn.save(states, tmp_path / "seeds.ckpt")
    assert leaves_equal(defn.load(tmp_path / "seeds.ckpt"), states)

    # --- The main loss falls on fittable data (same compiled train, 100 x N_STEPS updates) ---
    losses = []
    state, train_key = defn.init(key, spec, cfg), jax.random.PRNGKey(13)
    for _ in range(100):
        train_key, k = jax.random.split(train_key)
        state, m = defn.train(state, buffer, N_STEPS, k)
        falling = FALLING.get(name, "critic/loss" if "critic/loss" in m else "actor/loss")
        losses.append(float(np.mean(m[falling])))
    first, last = np.mean(losses[:5]), np.mean(losses[-5:])
    assert last < 0.5 * first, f"{name}: {falling} went from {first:.4f} to {last:.4f}"
