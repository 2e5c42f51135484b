import jax
import jax.numpy as jnp
import numpy as np
import pytest

from activerl.learners import td3bc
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
