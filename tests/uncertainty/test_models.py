"""One contract for every registered uncertainty model: shapes, training, determinism, save/load,
and errors that name what is wrong. Tiny networks on synthetic data; every fit uses the same
config and step count so each model's training compiles once."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from activerl.datasets.replay_buffer import ReplayBuffer
from activerl.datasets.transitions import DataSpec, Transitions
from activerl.uncertainty import get_uncertainty_model, score_in_chunks
from activerl.uncertainty.metrics import disagreement
from activerl.uncertainty.representation import state_embeddings

MODELS = ("representation", "dynamics", "rnd")
# recent_fraction > 0 so the mixed sampling path is compiled and exercised everywhere
SMALL = {
    "representation": dict(hidden=32, embed_dim=8, batch_size=64, recent_fraction=0.25),
    "dynamics": dict(hidden=(32, 32), batch_size=64, recent_fraction=0.25),
    "rnd": dict(hidden=(32,), out_dim=8, batch_size=64, recent_fraction=0.25),
}
STEPS = 300


def synthetic_transitions(n: int = 2000, seed: int = 0) -> Transitions:
    """A point mass in [-1, 1]^2 with velocity; s' = s + 0.1 * (v, a)."""
    rng = np.random.default_rng(seed)
    obs = np.concatenate([rng.uniform(-1, 1, (n, 2)), rng.normal(0, 0.3, (n, 2))], 1).astype(np.float32)
    act = rng.uniform(-1, 1, (n, 2)).astype(np.float32)
    nxt = obs + 0.1 * np.concatenate([obs[:, 2:], act], 1)
    return Transitions(obs, act, np.zeros(n, np.float32), nxt.astype(np.float32), np.zeros(n, bool),
                       np.zeros(n, bool), np.zeros(n, np.int64))


@pytest.fixture(scope="module")
def data():
    t = synthetic_transitions()
    return t, DataSpec.from_transitions(t), ReplayBuffer.from_transitions(t).arrays()


@pytest.fixture(scope="module")
def trained(data):
    """name -> (model, state after STEPS steps, metrics), computed once per model."""
    _, spec, buf = data
    cache = {}

    def get(name):
        if name not in cache:
            model, state = make(name, spec)
            cache[name] = (model, *model.fit(state, buf, STEPS, jax.random.PRNGKey(1)))
        return cache[name]

    return get


def make(name, spec, seed=0, **overrides):
    model = get_uncertainty_model(name)
    return model, model.init(jax.random.PRNGKey(seed), spec, model.config_cls(**{**SMALL[name], **overrides}))


def probes(t: Transitions, m: int = 5):
    obs = jnp.asarray(t.observations[:6])
    actions = jnp.asarray(np.random.default_rng(1).uniform(-1, 1, (6, m, 2)), jnp.float32)
    return obs, actions


@pytest.mark.parametrize("name", MODELS)
def test_fit_shapes_and_loss_decreases(name, data, trained):
    t, _, _ = data
    model, state, metrics = trained(name)
    assert int(state.step) == STEPS
    assert metrics["loss"].shape == (STEPS,)
    loss = np.asarray(metrics["loss"])
    assert np.all(np.isfinite(loss))
    assert loss[-30:].mean() < 0.5 * loss[:30].mean()
    obs, actions = probes(t)
    u = model.state_uncertainty(state, obs)
    p = model.pair_uncertainty(state, obs, actions)
    assert u.shape == (6,) and p.shape == (6, 5)
    assert np.all(np.isfinite(u)) and np.all(np.asarray(u) >= 0)
    assert np.all(np.isfinite(p)) and np.all(np.asarray(p) >= 0)


@pytest.mark.parametrize("name", MODELS)
def test_pair_scores_do_not_depend_on_batching(name, data, trained):
    t, _, _ = data
    model, state, _ = trained(name)
    obs, actions = probes(t)
    together = np.asarray(model.pair_uncertainty(state, obs, actions))
    one_by_one = np.concatenate([np.asarray(model.pair_uncertainty(state, obs[b:b + 1], actions[b:b + 1]))
                                 for b in range(len(obs))])
    np.testing.assert_allclose(together, one_by_one, rtol=1e-5, atol=1e-6)
    # each action is scored on its own: permuting the M actions permutes the scores
    perm = np.array([3, 0, 4, 1, 2])
    np.testing.assert_allclose(np.asarray(model.pair_uncertainty(state, obs, actions[:, perm])),
                               together[:, perm], rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("name", MODELS)
def test_state_scores_in_chunks_equal_one_call(name, data, trained):
    t, _, _ = data
    model, state, _ = trained(name)
    obs = np.asarray(t.observations[:23])
    whole = np.asarray(model.state_uncertainty(state, obs))
    for pad in (False, True):  # 23 = 4 chunks of 5 + 3: the last chunk is short, or padded to 5
        np.testing.assert_allclose(score_in_chunks(model.state_uncertainty, state, obs, 5, pad=pad),
                                   whole, rtol=1e-5, atol=1e-6)
    assert score_in_chunks(model.state_uncertainty, state, obs[:0], 5, pad=True).shape == (0,)
    with pytest.raises(ValueError, match="chunk"):
        score_in_chunks(model.state_uncertainty, state, obs, 0)


@pytest.mark.parametrize("name", MODELS)
def test_same_seed_same_scores_other_seed_other_scores(name, data, trained):
    t, spec, buf = data
    obs, _ = probes(t)
    model, state, _ = trained(name)
    runs = [np.asarray(model.state_uncertainty(state, obs))]
    for init_seed, fit_seed in ((0, 1), (0, 2), (3, 1)):
        model, state = make(name, spec, seed=init_seed)
        state, _ = model.fit(state, buf, STEPS, jax.random.PRNGKey(fit_seed))
        runs.append(np.asarray(model.state_uncertainty(state, obs)))
    np.testing.assert_array_equal(runs[0], runs[1])
    assert not np.allclose(runs[0], runs[2])
    assert not np.allclose(runs[0], runs[3])


@pytest.mark.parametrize("name", MODELS)
def test_save_load_gives_identical_scores_and_training(name, data, trained, tmp_path):
    t, _, buf = data
    model, state, _ = trained(name)
    path = tmp_path / f"{name}.msgpack"
    model.save(state, path)
    assert not list(tmp_path.glob("*.tmp*"))
    loaded = model.load(path)
    assert loaded.config == state.config and loaded.spec == state.spec
    obs, actions = probes(t)
    np.testing.assert_array_equal(model.state_uncertainty(loaded, obs), model.state_uncertainty(state, obs))
    np.testing.assert_array_equal(model.pair_uncertainty(loaded, obs, actions),
                                  model.pair_uncertainty(state, obs, actions))
    # resuming equals not stopping: the optimiser state and step were saved too
    a, _ = model.fit(state, buf, STEPS, jax.random.PRNGKey(5))
    b, _ = model.fit(loaded, buf, STEPS, jax.random.PRNGKey(5))
    assert int(b.step) == 2 * STEPS
    for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b), strict=True):
        np.testing.assert_array_equal(x, y)


def test_load_refuses_other_models_and_missing_files(data, tmp_path):
    _, spec, _ = data
    model, state = make("dynamics", spec)
    model.save(state, tmp_path / "dyn.msgpack")
    with pytest.raises(ValueError, match="holds a 'dynamics' model, expected 'representation'"):
        get_uncertainty_model("representation").load(tmp_path / "dyn.msgpack")
    with pytest.raises(FileNotFoundError, match="nope.msgpack"):
        model.load(tmp_path / "nope.msgpack")
    (tmp_path / "junk.msgpack").write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="junk.msgpack"):
        model.load(tmp_path / "junk.msgpack")


@pytest.mark.parametrize("name", MODELS)
def test_wrong_shapes_are_named(name, data, trained):
    t, _, _ = data
    model, state, _ = trained(name)
    obs, actions = probes(t)
    with pytest.raises(ValueError, match="`obs` of shape"):
        model.state_uncertainty(state, obs[:, :3])
    with pytest.raises(ValueError, match="`actions` of shape"):
        model.pair_uncertainty(state, obs, actions[:, :, :1])
    with pytest.raises(ValueError, match="`actions` of shape"):
        model.pair_uncertainty(state, obs, actions[:, 0])


def test_bad_configs_and_names_are_named():
    rep = get_uncertainty_model("representation").config_cls
    with pytest.raises(ValueError, match="unknown uncertainty metric 'median'"):
        rep(metric="median")
    with pytest.raises(ValueError, match="num_members"):
        rep(num_members=1)
    with pytest.raises(ValueError, match="recent_fraction"):
        get_uncertainty_model("dynamics").config_cls(recent_fraction=1.5)
    with pytest.raises(ValueError, match="unknown uncertainty model 'ensemble'; known: dynamics, "
                                         "representation, rnd"):
        get_uncertainty_model("ensemble")


def test_representation_scores_are_the_metric_of_its_embeddings(data, trained):
    t, _, _ = data
    obs, _ = probes(t)
    model, trained_state, _ = trained("representation")
    for metric in ("max", "min", "var"):
        # the metric only enters scoring, so the trained state is reused under another config
        state = trained_state.replace(config=dataclasses.replace(trained_state.config, metric=metric))
        z = np.asarray(state_embeddings(state, obs))  # [K, B, D]
        assert z.shape == (5, 6, 8)
        np.testing.assert_allclose(model.state_uncertainty(state, obs), disagreement(jnp.asarray(z), metric),
                                   rtol=1e-6)
        # members are independent: no two members embed alike
        assert np.all(np.asarray(disagreement(jnp.asarray(z), "min")) > 0)


def test_dynamics_one_member_per_step_updates_exactly_one_member(data):
    _, spec, buf = data
    model, state = make("dynamics", spec, one_member_per_step=True)
    after, _ = model.fit(state, buf, 1, jax.random.PRNGKey(1))
    kernel_before = np.asarray(state.params["params"]["Dense_0"]["kernel"])  # [K, in, hidden]
    kernel_after = np.asarray(after.params["params"]["Dense_0"]["kernel"])
    changed = [not np.array_equal(kernel_before[k], kernel_after[k]) for k in range(5)]
    assert sum(changed) == 1


def test_vmapped_seeds_equal_single_runs(data):
    """Seeds through vmap (purejaxrl): seed k of a vmapped run equals a single run with key k."""
    t, spec, buf = data
    model = get_uncertainty_model("rnd")
    config = model.config_cls(**SMALL["rnd"])
    init_keys = jax.random.split(jax.random.PRNGKey(0), 2)
    fit_keys = jax.random.split(jax.random.PRNGKey(1), 2)
    states = jax.vmap(lambda k: model.init(k, spec, config))(init_keys)
    fit = jax.jit(jax.vmap(lambda s, k: model.fit(s, buf, STEPS, k)[0]))
    states = fit(states, fit_keys)
    obs, _ = probes(t)
    together = jax.vmap(lambda s: model.state_uncertainty(s, obs))(states)  # [seeds, B]
    for k in range(2):
        single, _ = model.fit(model.init(init_keys[k], spec, config), buf, STEPS, fit_keys[k])
        np.testing.assert_allclose(together[k], model.state_uncertainty(single, obs), rtol=1e-5, atol=1e-6)
