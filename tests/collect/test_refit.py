"""The one epoch path (`collect.refit.refit`) that the experiment loop and the ask/tell agent share."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from activerl.collect.refit import AgentState, RefitPlan, TrainWhileCollecting, refit
from activerl.datasets.replay_buffer import ReplayBuffer
from activerl.datasets.transitions import DataSpec
from activerl.learners.protocol import get_learner
from activerl.uncertainty.protocol import get_uncertainty_model
from activerl.uncertainty.representation import RepresentationConfig
from tests.learners.contract import make_dataset, tiny_config

MODEL = RepresentationConfig(hidden=16, embed_dim=4, num_members=3, batch_size=16)


FIELDS = ("observations", "actions", "rewards", "next_observations", "terminals", "timeouts", "episode_ids")


def rows(data, start, stop):
    return dataclasses.replace(data, **{k: getattr(data, k)[start:stop] for k in FIELDS})


def fresh_state(extra=32):
    data = make_dataset(0)
    offline = rows(data, 0, 48)
    spec = DataSpec.from_transitions(offline)
    learner, model = get_learner("td3bc"), get_uncertainty_model("representation")
    state = AgentState(learner.init(jax.random.PRNGKey(0), spec, tiny_config("td3bc")),
                       model.init(jax.random.PRNGKey(1), spec, MODEL),
                       ReplayBuffer.from_transitions(offline, extra_capacity=extra))
    new = rows(data, 48, 64)
    return learner, model, state, new, len(offline)


def plan(**kw):
    return RefitPlan(**{"learner_steps": 12, "model_steps": 6, "learner_key": jax.random.PRNGKey(2),
                        "model_key": jax.random.PRNGKey(3), "chunk": 5, **kw})


def score(model):
    return lambda state, obs: float(model.state_uncertainty(state, jnp.asarray(obs)).mean())


def test_refit_adds_the_new_rows_then_trains_the_learner_and_the_model():
    learner, model, state, new, n_offline = fresh_state()
    before_learner, before_model = state.learner_state, state.model_state
    out, stats = refit(learner, model, state, new, plan(online_start=n_offline, learner_online_fraction=0.5),
                       state_uncertainty=score(model))
    assert out.buffer.size == n_offline + len(new) and out.buffer.recent_start == n_offline
    assert int(out.learner_state.step) == int(before_learner.step) + 12  # chunks of 5, 5, 2
    assert out.model_state is not before_model and state.learner_state is before_learner  # the input is kept
    assert set(stats) >= {"learner_metrics", "model_metrics", "new_uncertainty_before",
                          "new_uncertainty_after"}
    assert all(np.isfinite(v) for v in stats["learner_metrics"].values())


def test_refit_is_seeded_by_its_plan_keys():
    runs = []
    for learner_key in (2, 2, 9):
        learner, model, state, new, _ = fresh_state()
        out, _ = refit(learner, model, state, new, plan(learner_key=jax.random.PRNGKey(learner_key)))
        runs.append(np.asarray(jax.tree_util.tree_leaves(out.learner_state.actor)[0]))
    assert np.array_equal(runs[0], runs[1]) and not np.array_equal(runs[0], runs[2])


def test_agent_refit_takes_the_same_path_and_sets_the_threshold():
    from activerl.collect.agent import ActiveAgent
    from activerl.collect.config import AgentConfig

    learner, model, state, new, n_offline = fresh_state()
    agent = ActiveAgent(AgentConfig(), learner, state.learner_state, model, state.model_state, state.buffer,
                        seed=0)
    for i in range(len(new)):
        agent.observe(new.observations[i], new.actions[i], new.rewards[i], new.next_observations[i],
                      bool(new.terminals[i]), timeout=i == len(new) - 1)
    stats = agent.refit(model_steps=4, learner_steps=3)
    assert agent.buffer.size == n_offline + len(new) and int(agent.learner_state.step) == 3
    assert agent.state.threshold == stats["threshold"] > float("-inf")


def test_an_empty_buffer_is_not_trained_on():
    learner, model, state, new, _ = fresh_state()
    empty = AgentState(state.learner_state, state.model_state, ReplayBuffer(capacity=8, obs_dim=new.obs_dim,
                                                                            act_dim=new.act_dim))
    out, stats = refit(learner, model, empty, rows(new, 0, 0), plan())
    assert stats == {"new_transitions": 0} and out is empty


@pytest.mark.parametrize("chunk", [3, 12])
def test_chunks_only_split_the_work(chunk):
    learner, model, state, new, _ = fresh_state()
    out, _ = refit(learner, model, state, new, plan(chunk=chunk))
    assert int(out.learner_state.step) == 12


def test_training_while_collecting_spreads_the_updates_and_waits_for_a_batch():
    from activerl.collect.agent import ActiveAgent
    from activerl.collect.config import AgentConfig

    learner, model, state, new, n_offline = fresh_state()
    empty = ReplayBuffer(capacity=64, obs_dim=new.obs_dim, act_dim=new.act_dim)  # no offline data
    agent = ActiveAgent(AgentConfig(), learner, state.learner_state, model, state.model_state, empty, seed=0)
    trainer = TrainWhileCollecting(learner, agent, total=10, budget=16, key=jax.random.PRNGKey(2),
                                   batch_size=6, chunk=4)
    steps = []
    for start in range(0, 16, 4):  # handed 4 rows at a time, as a collector with every = 4 does
        trainer(rows(new, start, start + 4), start + 4)
        steps.append(int(agent.learner_state.step))
    # floor(10 * collected / 16) in all, none until the buffer holds a batch of 6: 4 rows wait
    assert steps == [0, 5, 7, 10] and agent.buffer.size == 16 and trainer.calls == 3
    assert trainer.metrics and all(np.isfinite(v) for v in trainer.metrics.values())
    # the refit after it adds nothing again: it marks the collection recent and fits the model
    out, _ = refit(learner, model, agent.state, new, plan(learner_steps=0, new_in_buffer=True))
    assert out.buffer.size == 16 and out.buffer.recent_start == 0 and int(out.learner_state.step) == 10
