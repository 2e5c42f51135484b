"""Our learners against d3rlpy 2.8 from the same weights on the same batches (issue 45).

Each test copies one fresh state's weights into d3rlpy's counterpart, feeds both the same raw
batch (and, for TD3+BC, the same target-smoothing noise), and compares losses, gradients and the
updated online and target weights. Skipped without the `bench` extra (torch, d3rlpy).
"""

import dataclasses
from unittest import mock

import jax
import jax.numpy as jnp
import numpy as np
import pytest

pytest.importorskip("torch")
pytest.importorskip("d3rlpy")

import torch  # noqa: E402

torch.set_num_threads(1)  # a shared 2-core machine: threads contend (40x slower measured)

from activerl.datasets.replay_buffer import Batch  # noqa: E402
from activerl.datasets.transitions import DataSpec, Transitions  # noqa: E402
from activerl.learners import bc, cql, d3rlpy_peer, iql, td3bc  # noqa: E402

OBS, ACT, B = 4, 2, 64
SPEC = DataSpec(obs_dim=OBS, act_dim=ACT, action_low=(-1.0,) * ACT, action_high=(1.0,) * ACT,
                obs_mean=(0.3, -1.2, 0.05, 2.0), obs_std=(1.7, 0.6, 1.1, 0.9))
# Adam's first steps move a weight by ~lr = 3e-4 times g / (|g| + 1e-8): where |g| ~ 1e-8 float
# rounding of g moves that weight's step by a good part of lr. So the networks count as the same
# when nearly every weight agrees to 1e-6 and none differs by 0.2 lr; a different update moves
# most weights by ~lr.
ATOL, QUANTILE_ATOL = 6e-5, 1e-6


def batch(i: int) -> Batch:
    r = np.random.default_rng(100 + i)
    return Batch(observations=jnp.asarray(r.normal(size=(B, OBS)), jnp.float32),
                 actions=jnp.asarray(r.uniform(-1, 1, (B, ACT)), jnp.float32),
                 rewards=jnp.asarray(r.normal(size=B), jnp.float32),
                 next_observations=jnp.asarray(r.normal(size=(B, OBS)), jnp.float32),
                 terminals=jnp.asarray(r.uniform(size=B) < 0.2, jnp.float32))


def abs_diffs(a, b) -> np.ndarray:
    pairs = zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b), strict=True)
    return np.concatenate([np.abs(np.asarray(x) - np.asarray(y)).ravel() for x, y in pairs])


def max_diff(a, b) -> float:
    return float(abs_diffs(a, b).max())


def assert_same_networks(algo, state, atol=ATOL, quantile_atol=QUANTILE_ATOL):
    for name, params in d3rlpy_peer.params_from_d3rlpy(algo, state).items():
        d = abs_diffs(params, getattr(state, name))
        q = np.quantile(d, 0.999)
        assert d.max() < atol and q < quantile_atol, (name, d.max(), q)


def injected_noise(key):
    """torch.randn returning our standard-normal draw for `key` (TD3's target smoothing)."""
    noise = np.asarray(jax.random.normal(key, (B, ACT)))
    return mock.patch("torch.randn", lambda *a, **k: torch.from_numpy(noise.copy()))


def test_weights_copy_both_ways_exactly():
    for module, cfg in ((td3bc, td3bc.TD3BCConfig()), (iql, iql.IQLConfig()), (bc, bc.BCConfig())):
        state = module.init(jax.random.PRNGKey(0), SPEC, cfg)
        algo = d3rlpy_peer.make_algo(module.__name__.rsplit(".", 1)[1], cfg, SPEC)
        d3rlpy_peer.copy_to_d3rlpy(state, algo)
        assert_same_networks(algo, state, atol=1e-7, quantile_atol=1e-7)
        obs = np.random.default_rng(0).normal(size=(8, OBS)).astype(np.float32)
        ours = np.asarray(module.act(state, jnp.asarray(obs)))
        np.testing.assert_allclose(algo.predict(obs), ours, atol=1e-6)


def test_td3bc_update_matches_d3rlpy_loss_gradients_weights_and_targets():
    cfg = td3bc.TD3BCConfig()
    state = td3bc.init(jax.random.PRNGKey(0), SPEC, cfg)
    algo = d3rlpy_peer.make_algo("td3bc", cfg, SPEC)
    d3rlpy_peer.copy_to_d3rlpy(state, algo)
    for i in range(4):  # steps 0 and 2 update the actor and the targets, 1 and 3 only the critic
        b, key = batch(i), jax.random.PRNGKey(7 + i)
        grads = jax.grad(lambda p, s=state, b=b, k=key: td3bc.critic_loss(p, s, prepared(s, b), k)[0])(
            state.critic)
        with injected_noise(key):
            theirs = algo.update(d3rlpy_peer.minibatch(b))
        state, ours = td3bc.update(state, b, key)
        assert theirs["critic_loss"] == pytest.approx(float(ours["critic/loss"]), rel=1e-4)
        if i % 2 == 0:
            assert theirs["actor_loss"] == pytest.approx(float(ours["actor/loss"]), rel=1e-4)
            assert theirs["bc_loss"] == pytest.approx(float(ours["actor/bc_mse"]), rel=1e-4)
        else:  # a critic-only step: the critics' .grad is this step's critic gradient
            torch_grads = d3rlpy_peer._critics_from_torch(_grads_as_modules(algo.impl.modules.q_funcs))
            scale = max(float(jnp.max(jnp.abs(g))) for g in jax.tree_util.tree_leaves(grads))
            assert max_diff(torch_grads, grads) < 1e-4 * scale  # the weights differ by rounding already
        assert_same_networks(algo, state)


def prepared(state, b):
    from activerl.learners.networks import prepare_batch

    return prepare_batch(state.spec, b, state.config.normalize_obs)


def _grads_as_modules(q_funcs):
    """A copy of `q_funcs` whose weights are their gradients."""
    import copy

    out = copy.deepcopy(q_funcs)
    with torch.no_grad():
        for p, g in zip(out.parameters(), q_funcs.parameters(), strict=True):
            p.copy_(g.grad)
    return out


def test_iql_matches_d3rlpy_with_its_order_and_log_std_and_not_without():
    base = iql.IQLConfig(actor_lr_cosine_steps=0)
    matched = dataclasses.replace(base, log_std_sigmoid=True, q_target_after_value_step=False)
    for cfg, same in ((matched, True), (base, False)):
        state = iql.init(jax.random.PRNGKey(0), SPEC, cfg)
        algo = d3rlpy_peer.make_algo("iql", cfg, SPEC)
        d3rlpy_peer.copy_to_d3rlpy(state, algo)
        for i in range(3):
            theirs = algo.update(d3rlpy_peer.minibatch(batch(i)))
            state, ours = iql.update(state, batch(i), jax.random.PRNGKey(i))
            if same:
                assert theirs["q_loss"] == pytest.approx(float(ours["critic/loss"]), rel=1e-4)
                assert theirs["v_loss"] == pytest.approx(float(ours["value/loss"]), rel=1e-4)
                assert theirs["actor_loss"] == pytest.approx(float(ours["actor/loss"]), rel=1e-4)
                assert_same_networks(algo, state)
        params = d3rlpy_peer.params_from_d3rlpy(algo, state)
        if not same:
            # The reference order's critic target uses the just-stepped V: the critics part.
            assert max_diff(params["critic"], state.critic) > 1e-4
            # Same policy, other log-std parametrisation: Adam steps the log-std differently.
            assert max_diff(params["actor"]["params"]["log_std"], state.actor["params"]["log_std"]) > 1e-4


def test_iql_actor_cosine_schedule_matches_d3rlpy_cosine_annealing():
    cfg = iql.IQLConfig(actor_lr_cosine_steps=4, log_std_sigmoid=True, q_target_after_value_step=False)
    state = iql.init(jax.random.PRNGKey(0), SPEC, cfg)
    algo = d3rlpy_peer.make_algo("iql", cfg, SPEC)
    d3rlpy_peer.copy_to_d3rlpy(state, algo)
    for i in range(4):
        algo.update(d3rlpy_peer.minibatch(batch(i)))
        state, _ = iql.update(state, batch(i), jax.random.PRNGKey(i))
    assert_same_networks(algo, state)


def test_cql_conservative_penalty_matches_d3rlpy_on_the_same_samples():
    """The CQL(H) gap, logsumexp over uniform, pi(s) and pi(s') proposals minus Q(data), per
    critic, from the same weights and the same proposal draws. (The rest of the update differs
    by design: d3rlpy backs up the mean action tanh(mu(s')), ours a sample as the reference code;
    d3rlpy steps the critic, then the temperature, then the actor on the updated critic.)"""
    cfg = cql.CQLConfig()
    state = cql.init(jax.random.PRNGKey(0), SPEC, cfg)
    algo = d3rlpy_peer.make_algo("cql", cfg, SPEC)
    d3rlpy_peer.copy_to_d3rlpy(state, algo)
    b, key = batch(0), jax.random.PRNGKey(3)
    n = cfg.cql_n_actions
    # Our draws, as cql.update derives them.
    critic_key, _ = jax.random.split(key)
    _, rand_key, curr_key, next_key = jax.random.split(critic_key, 4)
    rand = np.asarray(jax.random.uniform(rand_key, (n, B, ACT), minval=-1.0, maxval=1.0))
    normals = [np.asarray(jax.vmap(lambda k: jax.random.normal(k, (B, ACT)))(jax.random.split(k, n)))
               for k in (curr_key, next_key)]
    queue = [*normals, np.zeros((B, ACT), np.float32)]  # then the actor's own sample (not compared)

    def standard_normal(shape, dtype, device):
        eps = queue.pop(0)
        assert tuple(shape) == eps.shape
        return torch.from_numpy(np.asarray(eps, np.float32).copy())

    def uniform_(tensor, low, high):  # d3rlpy's rows are (state b, sample j) -> b * n + j
        return tensor.copy_(torch.from_numpy(rand.transpose(1, 0, 2).reshape(B * n, ACT).copy()))

    with mock.patch("torch.distributions.normal._standard_normal", standard_normal), \
            mock.patch.object(torch.Tensor, "uniform_", uniform_):
        theirs = algo.update(d3rlpy_peer.minibatch(b))
    _, ours = cql.update(state, b, key)
    # d3rlpy: sum over critics of alpha' * weight * (gap - threshold), alpha' = 1, threshold 0.
    expected = cfg.cql_alpha * 2 * float(ours["critic/cql_gap"])
    assert theirs["conservative_loss"] == pytest.approx(expected, rel=1e-5)


def test_bc_update_matches_d3rlpy():
    cfg = bc.BCConfig(batch_size=B)
    state = bc.init(jax.random.PRNGKey(0), SPEC, cfg)
    algo = d3rlpy_peer.make_algo("bc", cfg, SPEC)
    d3rlpy_peer.copy_to_d3rlpy(state, algo)
    for i in range(3):
        theirs = algo.update(d3rlpy_peer.minibatch(batch(i)))
        state, ours = bc.update(state, batch(i), jax.random.PRNGKey(i))
        assert theirs["loss"] == pytest.approx(float(ours["actor/loss"]), rel=1e-4)
    assert_same_networks(algo, state)


def test_d3rlpy_optimisers_are_our_adam():
    """optax.adam(lr): betas (0.9, 0.999), eps 1e-8, no weight decay; d3rlpy's AdamFactory too."""
    for name, cfg in (("td3bc", td3bc.TD3BCConfig()), ("iql", iql.IQLConfig()), ("bc", bc.BCConfig())):
        groups = d3rlpy_peer.adam_hyperparameters(d3rlpy_peer.make_algo(name, cfg, SPEC))
        assert groups, name
        for g in groups:
            assert (g["betas"], g["eps"], g["weight_decay"], g["amsgrad"]) == ((0.9, 0.999), 1e-8, 0, False)
        lrs = sorted(g["lr"] for g in groups)
        expected = [cfg.lr] if name == "bc" else [cfg.actor_lr, cfg.critic_lr]
        assert lrs == pytest.approx(sorted(expected)), name


def test_pytorch_init_draws_as_torch_linear_and_flax_init_does_not():
    algo = d3rlpy_peer.make_algo("td3bc", td3bc.TD3BCConfig(), SPEC)
    theirs = d3rlpy_peer.params_from_d3rlpy(algo, td3bc.init(jax.random.PRNGKey(0), SPEC))["critic"]
    for init, ratio in (("pytorch", 1.0), ("flax", np.sqrt(3.0))):
        ours = td3bc.init(jax.random.PRNGKey(0), SPEC, td3bc.TD3BCConfig(network_init=init)).critic
        mlp_o, mlp_t = ours["params"]["VmapCritic_0"]["MLP_0"], theirs["params"]["VmapCritic_0"]["MLP_0"]
        for layer in ("Dense_0", "Dense_1"):
            k_o, k_t = np.asarray(mlp_o[layer]["kernel"]), np.asarray(mlp_t[layer]["kernel"])
            assert k_o.std() / k_t.std() == pytest.approx(ratio, rel=0.05), (init, layer)
            bound = 1 / np.sqrt(k_o.shape[-2])
            b_o = np.asarray(mlp_o[layer]["bias"])
            if init == "pytorch":
                assert np.abs(k_o).max() <= bound and np.abs(b_o).max() <= bound
                assert b_o.std() == pytest.approx(bound / np.sqrt(3.0), rel=0.15)
            else:
                assert np.all(b_o == 0.0)


def transitions_with_episode_ends() -> Transitions:
    """Two time-out chains and one terminal chain (7 + 5 + 4 rows)."""
    r = np.random.default_rng(3)
    obs, nxt, ends, terms = [], [], [], []
    for length, terminal in ((7, False), (5, False), (4, True)):
        chain = r.normal(size=(length + 1, OBS)).astype(np.float32)
        obs.append(chain[:-1])
        nxt.append(chain[1:])
        ends.append(np.arange(length) == length - 1)
        terms.append(terminal)
    n = sum(len(o) for o in obs)
    terminals = np.concatenate([e & t for e, t in zip(ends, terms, strict=True)])
    return Transitions(
        observations=np.concatenate(obs), actions=r.uniform(-1, 1, (n, ACT)).astype(np.float32),
        rewards=r.normal(size=n).astype(np.float32), next_observations=np.concatenate(nxt),
        terminals=terminals, timeouts=np.concatenate(ends) & ~terminals,
        episode_ids=np.repeat(np.arange(3), [7, 5, 4]))


def test_replay_buffer_holds_exactly_our_transitions_and_mdpdataset_drops_time_out_ends():
    import d3rlpy

    t = transitions_with_episode_ends()
    buf = d3rlpy_peer.replay_buffer(t)
    picked = [buf.transition_picker(ep, i) for ep in buf.episodes for i in range(ep.transition_count)]
    assert len(picked) == len(t) == 16
    np.testing.assert_array_equal(np.stack([p.observation for p in picked]), t.observations)
    np.testing.assert_array_equal(np.stack([p.action for p in picked]), t.actions)
    np.testing.assert_array_equal(np.concatenate([p.reward for p in picked]), t.rewards)
    np.testing.assert_array_equal([p.terminal for p in picked], t.terminals.astype(np.float32))
    live = ~t.terminals  # d3rlpy gives a terminal transition a zero next observation, masked
    next_obs = np.stack([p.next_observation for p in picked])
    np.testing.assert_array_equal(next_obs[live], t.next_observations[live])
    # d3rlpy's own MDPDataset from the flat arrays keeps T - 1 of a time-out episode's T rows.
    flat = d3rlpy.dataset.MDPDataset(t.observations, t.actions, t.rewards, t.terminals, t.timeouts)
    assert flat.transition_count == len(t) - 2


def test_d3rlpy_fits_our_observation_statistics():
    t = transitions_with_episode_ends()
    spec = DataSpec.from_transitions(t)
    algo = d3rlpy_peer.make_algo("td3bc", td3bc.TD3BCConfig(), spec, fit_scaler=True)
    d3rlpy_peer.fit_scalers(algo, d3rlpy_peer.replay_buffer(t))
    scaler = algo.config.observation_scaler
    np.testing.assert_allclose(scaler.mean, spec.obs_mean, atol=1e-6)
    np.testing.assert_allclose(np.asarray(scaler.std) + scaler.eps, spec.obs_std, atol=1e-6)  # eps 1e-3 both


def test_peer_actor_is_evaluated_like_our_policy():
    from activerl.experiment.evaluation import evaluate
    from activerl.learners import get_learner
    from activerl.tasks import get_task

    task = get_task("maze2d-umaze")
    cfg = td3bc.TD3BCConfig()
    spec = DataSpec(obs_dim=4, act_dim=2, action_low=(-1.0,) * 2, action_high=(1.0,) * 2,
                    obs_mean=(2.0, 2.0, 0.0, 0.0), obs_std=(1.0, 1.0, 2.0, 2.0))
    state = td3bc.init(jax.random.PRNGKey(1), spec, cfg)
    algo = d3rlpy_peer.make_algo("td3bc", cfg, spec)
    d3rlpy_peer.copy_to_d3rlpy(state, algo)
    defn, placeholder = d3rlpy_peer.peer_actor(algo, spec)
    ours = evaluate(task, get_learner("td3bc"), state, 2, seed=5)
    theirs = evaluate(task, defn, placeholder, 2, seed=5)
    np.testing.assert_allclose(theirs, ours, atol=1e-3)


def test_d3rlpy_get_minari_pairs_later_episodes_with_shifted_observations(tmp_path, monkeypatch):
    """d3rlpy 2.8's `datasets.get_minari` concatenates Minari's T + 1 observations per episode
    and slices them by the T action rows: episode k's observations run k rows behind its actions
    (why `d3rlpy_peer.replay_buffer` builds its own episodes)."""
    import d3rlpy

    from activerl.datasets.cache import minari_root
    from activerl.tasks import get_task

    monkeypatch.setenv("ACTIVERL_DATA_DIR", str(tmp_path))
    task = get_task("maze2d-umaze", num_samples=1200)
    t = task.offline_dataset(progress=False)
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(minari_root()))
    with mock.patch("d3rlpy.datasets.GymnasiumTimeLimit", lambda env, max_episode_steps: env):
        dataset, _ = d3rlpy.datasets.get_minari(task.full_dataset_id)
    k, start = 2, 2 * task.horizon
    ep = dataset.episodes[k]
    np.testing.assert_array_equal(ep.actions[0], t.actions[start])
    assert not np.array_equal(ep.observations[0], t.observations[start])
    np.testing.assert_array_equal(ep.observations[k], t.observations[start])  # k rows late
    mine = d3rlpy_peer.replay_buffer(t).episodes[k]
    np.testing.assert_array_equal(mine.observations[0], t.observations[start])


@pytest.mark.parametrize("side", ["ours", "d3rlpy"])
def test_parity_benchmark_resumes_each_side_as_if_uninterrupted(tmp_path, side):
    import argparse

    from tests.benchmark_scripts import load_benchmark

    parity = load_benchmark("learner_parity")
    t = transitions_with_episode_ends()
    spec = DataSpec.from_transitions(t)
    cfg = td3bc.TD3BCConfig(hidden_dims=(16, 16), batch_size=8)
    rows = parity.probe_rows(t)
    probe = (t.observations[rows], t.actions[rows])
    init_state = td3bc.init(jax.random.PRNGKey(0), spec, cfg)

    def run(out, steps):
        args = argparse.Namespace(steps=steps, chunk=3, torch_threads=1, ours_scaler=False, same_init=False,
                                  d3rlpy_get_minari=False)
        if side == "ours":
            return parity.train_ours("td3bc", cfg, t, spec, 0, args, out, probe)[1]
        return parity.train_d3rlpy("td3bc", cfg, t, spec, 0, args, out, probe, init_state, {})

    straight = run(tmp_path / "straight", 6)
    run(tmp_path / "resumed", 3)
    resumed = run(tmp_path / "resumed", 6)
    if side == "ours":
        assert max_diff(straight.actor, resumed.actor) == 0.0
        assert max_diff(straight.critic, resumed.critic) == 0.0
    else:
        a, b = (d3rlpy_peer.params_from_d3rlpy(x, init_state) for x in (straight, resumed))
        assert max_diff(a, b) == 0.0
    chunks = parity.read_json(tmp_path / "resumed" / "chunks.json")
    assert [c["steps"] for c in chunks] == [3, 6]
    assert chunks == [{**c, "train_seconds": c2["train_seconds"]} for c, c2 in
                      zip(parity.read_json(tmp_path / "straight" / "chunks.json"), chunks, strict=True)]
