"""The learner options added for parity with d3rlpy (issue 45), without torch: defaults unchanged,
each option doing what it names, invalid values named in the error."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from activerl.datasets.replay_buffer import Batch
from activerl.datasets.transitions import DataSpec
from activerl.experiment.config import key_dict
from activerl.learners import bc, cql, get_learner, iql, sac, td3bc
from tests.benchmark_scripts import load_benchmark

SPEC = DataSpec(obs_dim=3, act_dim=2, action_low=(-1.0,) * 2, action_high=(1.0,) * 2,
                obs_mean=(0.0,) * 3, obs_std=(1.0,) * 3)
CONFIGS = (td3bc.TD3BCConfig, iql.IQLConfig, cql.CQLConfig, bc.BCConfig, sac.SACConfig)


def dense_layers(params):
    """(kernel, bias) of every Dense layer in a param tree."""
    out = []

    def walk(tree):
        if isinstance(tree, dict) and "kernel" in tree:
            out.append((np.asarray(tree["kernel"]), np.asarray(tree["bias"])))
        elif isinstance(tree, dict):
            for v in tree.values():
                walk(v)
    walk(params)
    return out


@pytest.mark.parametrize("name", ["td3bc", "iql", "cql", "bc", "sac"])
def test_pytorch_init_is_uniform_within_one_over_sqrt_fan_in_for_kernels_and_biases(name):
    defn = get_learner(name)
    state = defn.init(jax.random.PRNGKey(0), SPEC, defn.config_cls(network_init="pytorch"))
    flax_state = defn.init(jax.random.PRNGKey(0), SPEC, defn.config_cls())
    layers = dense_layers(state.actor) + dense_layers(getattr(state, "critic", {}))
    assert layers
    for kernel, bias in layers:
        bound = 1.0 / np.sqrt(kernel.shape[-2])
        assert np.abs(kernel).max() <= bound and np.abs(bias).max() <= bound
        assert np.all(bias != 0.0)  # biases drawn, not zero
        if bias.size >= 64:  # and spread over the whole interval
            assert np.abs(bias).max() > 0.9 * bound
    for _, bias in dense_layers(flax_state.actor):
        assert np.all(bias == 0.0)  # Flax's default, kept as the default


@pytest.mark.parametrize("cls", CONFIGS)
def test_network_init_is_checked_and_left_out_of_cache_keys_at_its_default(cls):
    with pytest.raises(ValueError, match=f"{cls.__name__}.network_init"):
        cls(network_init="torch")
    assert "network_init" not in key_dict(cls())
    assert key_dict(cls(network_init="pytorch"))["network_init"] == "pytorch"


def test_iql_options_default_to_the_reference_and_change_what_they_name():
    assert "log_std_sigmoid" not in key_dict(iql.IQLConfig())
    assert "q_target_after_value_step" not in key_dict(iql.IQLConfig())
    sig = iql.init(jax.random.PRNGKey(0), SPEC, iql.IQLConfig(log_std_sigmoid=True))
    out = iql._actor(sig.config, SPEC).apply(sig.actor, jnp.zeros((1, 3)))
    np.testing.assert_allclose(out.log_std, -1.5)  # -5 + sigmoid(0) * 7: d3rlpy's starting log-std
    ref = iql.init(jax.random.PRNGKey(0), SPEC, iql.IQLConfig())
    assert np.all(iql._actor(ref.config, SPEC).apply(ref.actor, jnp.zeros((1, 3))).log_std == 0.0)

    r = np.random.default_rng(0)
    b = Batch(observations=jnp.asarray(r.normal(size=(8, 3)), jnp.float32),
              actions=jnp.asarray(r.uniform(-1, 1, (8, 2)), jnp.float32),
              rewards=jnp.asarray(r.normal(size=8), jnp.float32),
              next_observations=jnp.asarray(r.normal(size=(8, 3)), jnp.float32), terminals=jnp.zeros(8))
    before = dataclasses.replace(iql.IQLConfig(), q_target_after_value_step=False)
    s_after, _ = iql.update(ref, b, jax.random.PRNGKey(0))
    s_before, _ = iql.update(ref.replace(config=before), b, jax.random.PRNGKey(0))
    # Same value and actor steps; only the critic's target V differs.
    assert jax.tree_util.tree_all(jax.tree_util.tree_map(jnp.array_equal, s_after.value, s_before.value))
    assert jax.tree_util.tree_all(jax.tree_util.tree_map(jnp.array_equal, s_after.actor, s_before.actor))
    same_critic = jax.tree_util.tree_map(jnp.array_equal, s_after.critic, s_before.critic)
    assert not jax.tree_util.tree_all(same_critic)
    # d3rlpy's order: the critic steps as if V had not moved.
    _, info = iql.critic_loss(ref.critic, ref, b)
    _, info_before = iql.critic_loss(ref.critic, s_before.replace(value=ref.value), b)
    assert float(info["critic/loss"]) == pytest.approx(float(info_before["critic/loss"]))


def test_parity_benchmark_parses_overrides_and_names_its_variant():
    parity = load_benchmark("learner_parity")
    cfg = parity.learner_config("iql", ["network_init=pytorch", "log_std_sigmoid=true", "expectile=0.9"])
    assert (cfg.network_init, cfg.log_std_sigmoid, cfg.expectile) == ("pytorch", True, 0.9)
    with pytest.raises(SystemExit, match="FIELD=VALUE"):
        parity.learner_config("td3bc", ["no_such_field=1"])
    assert parity.variant_name("td3bc", [], False, False) == "td3bc"
    assert parity.variant_name("td3bc", ["network_init=pytorch"], True, False) == \
        "td3bc+network_init=pytorch+same-init"


def test_parity_benchmark_shares_the_d3rlpy_side_across_ours_only_fields():
    parity = load_benchmark("learner_parity")
    assert parity.d3rlpy_variant_name("td3bc", ["network_init=pytorch"], False, False) == "td3bc"
    assert parity.d3rlpy_variant_name("iql", ["expectile=0.9", "log_std_sigmoid=true"], False, False) == \
        "iql+expectile=0.9"
    # d3rlpy starting from our initial weights depends on how ours are drawn
    assert parity.d3rlpy_variant_name("td3bc", ["network_init=pytorch"], True, False) == \
        "td3bc+network_init=pytorch+same-init"


def test_parity_benchmark_scores_on_d4rl_scale_where_it_can_and_counts_exits():
    from activerl.tasks import get_task

    parity = load_benchmark("learner_parity")
    roundabout = get_task("roundabout")
    assert parity.score_reference(get_task("maze2d-medium")) == "d4rl"
    assert parity.score_reference(roundabout) == "ours"
    results = [{"ours": {"returns": [1.0, 1.0]}, "d3rlpy": {"returns": [0.0, 5.0]}},
               {"ours": {"returns": [1.0, 0.0]}}]
    assert parity.outcome_line(roundabout, results) == \
        "ours east 75% west 0% other 25%; d3rlpy east 0% west 50% other 50%"
    assert parity.outcome_line(get_task("maze2d-medium"), results) == ""


def test_cql_reward_transform_is_the_update_on_transformed_rewards():
    """reward_scale and reward_shift act on the TD target alone: the update with (2, 0.5) equals
    the default update on rewards 2 r + 0.5, and differs from the default on r."""
    r = np.random.default_rng(0)
    batch = Batch(observations=jnp.asarray(r.normal(size=(8, 3)), jnp.float32),
                  actions=jnp.asarray(r.uniform(-1, 1, size=(8, 2)), jnp.float32),
                  rewards=jnp.asarray(r.integers(0, 2, size=8), jnp.float32),
                  next_observations=jnp.asarray(r.normal(size=(8, 3)), jnp.float32),
                  terminals=jnp.zeros(8, jnp.float32))
    key = jax.random.PRNGKey(1)
    scaled = cql.init(jax.random.PRNGKey(0), SPEC, cql.CQLConfig(reward_scale=2.0, reward_shift=0.5))
    plain = cql.init(jax.random.PRNGKey(0), SPEC, cql.CQLConfig())
    _, a = cql.update(scaled, batch, key)
    _, b = cql.update(plain, batch.replace(rewards=batch.rewards * 2.0 + 0.5), key)
    _, c = cql.update(plain, batch, key)
    assert float(a["critic/bellman"]) == pytest.approx(float(b["critic/bellman"]), rel=1e-6)
    assert float(a["critic/bellman"]) != pytest.approx(float(c["critic/bellman"]), rel=1e-3)
    assert "reward_scale" not in key_dict(cql.CQLConfig())


def test_parity_metrics_table_shows_a_side_that_did_not_run_as_a_dash(tmp_path):
    """An ours-only run (`--sides ours`) still gets its training metrics printed."""
    import json
    parity = load_benchmark("learner_parity")
    ours = tmp_path / "ours_variant"
    (ours / "seed0" / "ours").mkdir(parents=True)
    (ours / "seed0" / "ours" / "chunks.json").write_text(json.dumps(
        [{"steps": 100, "critic/loss": 2.0, "probe/q": -3.0, "probe/bc_error": 0.5}]))
    lines = parity.metrics_table({"ours": ours, "d3rlpy": tmp_path / "none"}, [0])
    assert lines[2] == "| 100 | 2 / - | -3 / - | 0.5 / - |"
