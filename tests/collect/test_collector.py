import dataclasses

import gymnasium as gym
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from activerl.collect import ActiveAgent, Collector
from activerl.collect.collector import Interleave
from activerl.datasets.replay_buffer import ReplayBuffer
from tests.collect.fakes import (
    LEARNER_STATE,
    MODEL_STATE,
    LineEnv,
    LineTask,
    agent_config,
    line_learner,
    line_model,
)


def make_agent(task, config, seed=0, learner=None, model=None):
    buffer = ReplayBuffer.from_transitions(task.offline_dataset(), extra_capacity=10_000)
    return ActiveAgent(
        config,
        learner or line_learner(),
        LEARNER_STATE,
        model or line_model(),
        MODEL_STATE,
        buffer,
        seed=seed,
    )


def check_flags(t, records):
    """Every trajectory ends with exactly one done flag, and only there."""
    ends = np.flatnonzero(t.terminals | t.timeouts)
    lengths = np.diff(np.concatenate([[-1], ends]))
    assert ends[-1] == len(t) - 1
    assert list(lengths) == [r.length for r in records]
    assert not np.any(t.terminals & t.timeouts)
    for r, end in zip(records, ends, strict=True):
        assert t.terminals[end] == (r.stop_reason == "terminal")
    # episode ids: constant within a trajectory, +1 across
    assert np.array_equal(np.unique(t.episode_ids), np.arange(len(records)) + t.episode_ids[0])


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    budget=st.integers(1, 400),
    horizon=st.integers(1, 60),
    min_steps=st.integers(1, 15),
    cap=st.one_of(st.none(), st.integers(15, 80)),
    percentile=st.floats(0.01, 99.99),
    start=st.sampled_from(["active", "random", "rho"]),
    terminal=st.booleans(),
)
def test_budget_is_spent_exactly(budget, horizon, min_steps, cap, percentile, start, terminal):
    task = LineTask(horizon=horizon, terminal_x=0.3 if terminal else None)
    cfg = agent_config(
        start__rule=start,
        exploration__epsilon=0.5,
        termination__min_trajectory_steps=min_steps,
        termination__max_trajectory_steps=cap,
        termination__threshold_percentile=percentile,
        exploration__num_action_samples=8,
    )
    agent = make_agent(task, cfg)
    agent.fit_threshold()
    env = task.make_env()
    t, records = Collector(task, env, agent).collect(budget, first_episode_id=7)
    assert len(t) == budget
    assert sum(r.length for r in records) == budget
    assert all(r.length >= 1 for r in records)
    assert env.resets == len(records)  # every trajectory began with a reset / reset_to
    check_flags(t, records)
    assert t.episode_ids[0] == 7
    # the budget cut is a time-out, never a terminal
    if records[-1].stop_reason == "budget":
        assert t.timeouts[-1] and not t.terminals[-1]
    for r in records:
        limit = horizon if cap is None else min(horizon, cap)
        assert r.length <= limit


def test_active_start_is_the_argmax_of_state_uncertainty():
    task = LineTask()
    agent = make_agent(task, agent_config(start__rule="active"))
    candidates = np.array([[0.1], [0.9], [-0.5], [0.3]], np.float32)
    assert agent.propose_start(candidates) == 1
    # scores the caller computed already are used as they are, and must be one per candidate
    assert agent.propose_start(candidates, np.array([0.0, 0.0, 5.0, 0.0])) == 2
    with pytest.raises(ValueError, match="one score per candidate, 4"):
        agent.propose_start(candidates, np.zeros(3))
    # collector: each trajectory starts at the most uncertain (largest x) of its candidates
    agent.reseed(3)
    t, records = Collector(task, task.make_env(), agent).collect(60, 0)
    for r in records:
        assert r.start_uncertainty == pytest.approx(r.candidates_max_uncertainty, abs=1e-6)


def test_random_start_is_not_always_the_argmax():
    task = LineTask()
    agent = make_agent(task, agent_config(start__rule="random"))
    candidates = np.linspace(-1, 1, 20)[:, None].astype(np.float32)
    picks = {agent.propose_start(candidates) for _ in range(50)}
    assert len(picks) > 5


def test_trajectory_stops_once_state_uncertainty_falls_below_threshold():
    # The policy pushes x down (drift -1), so uncertainty (= x) falls 0.1 per step from x = 0.9.
    task = LineTask(pool=[0.9])
    cfg = agent_config(
        start__rule="active",
        exploration__epsilon=0.0,
        termination__min_trajectory_steps=1,
        termination__max_trajectory_steps=None,
    )
    agent = make_agent(task, cfg, learner=line_learner(drift=-1.0))
    agent.threshold = 0.45
    # x after k steps = 0.9 - 0.1 k: first below 0.45 at k = 5.
    t, records = Collector(task, task.make_env(), agent).collect(50, 0)
    assert records[0].stop_reason == "known" and records[0].length == 5
    assert np.all(t.observations[:5, 0] >= 0.45 - 1e-6)
    assert t.next_observations[4, 0] < 0.45
    assert t.timeouts[4] and not t.terminals[4]


@pytest.mark.parametrize("termination, length", [("paper", 2), ("not-on-reward", 5)])
def test_unrewarded_rule_does_not_stop_on_a_rewarding_step(termination, length):
    # From x = 0.95 falling 0.1 per step, x < 0.8 (known) from step 2 on, but the reward
    # (x > 0.5) lasts until step 5 (x = 0.45): only the paper's rule stops at step 2.
    task = LineTask(pool=[0.95])
    cfg = agent_config(
        start__rule="active",
        exploration__epsilon=0.0,
        termination__min_trajectory_steps=1,
        termination__max_trajectory_steps=None,
        extensions__reward_stop=termination,
    )
    agent = make_agent(task, cfg, learner=line_learner(drift=-1.0))
    agent.threshold = 0.8
    t, records = Collector(task, task.make_env(), agent).collect(50, 0)
    assert records[0].stop_reason == "known" and records[0].length == length
    assert t.rewards[length - 1] == (0.0 if termination == "not-on-reward" else 1.0)


@pytest.mark.parametrize(
    "termination, reason, length",
    [
        ("paper", "known", 2),
        ("not-on-reward", "cap", 3),
        ("not-after-reward", "horizon", 20),
    ],
)
def test_until_reward_rule_runs_a_rewarded_trajectory_to_the_horizon(termination, reason, length):
    # From x = 0.95 falling 0.1 per step, the first step earns reward (x = 0.85 > 0.5) and x < 0.8
    # (known) from step 2: the paper's rule stops there, the unrewarded rule at the 3-step cap
    # (the reward lasts to step 4), the until-reward rule at neither, only at the 20-step horizon.
    task = LineTask(horizon=20, pool=[0.95])
    cfg = agent_config(
        start__rule="active",
        exploration__epsilon=0.0,
        termination__min_trajectory_steps=1,
        termination__max_trajectory_steps=3,
        extensions__reward_stop=termination,
    )
    agent = make_agent(task, cfg, learner=line_learner(drift=-1.0))
    agent.threshold = 0.8
    t, records = Collector(task, task.make_env(), agent).collect(50, 0)
    assert (records[0].stop_reason, records[0].length) == (reason, length)
    check_flags(t, records)


def test_until_reward_rule_stops_like_the_papers_before_any_reward():
    # From x = 0.45 (no reward: x <= 0.5) falling 0.1 per step, known (x < 0.3) at step 2.
    task = LineTask(horizon=20, pool=[0.45])
    lengths = {}
    for rule in ("paper", "not-after-reward"):
        cfg = agent_config(
            start__rule="active",
            exploration__epsilon=0.0,
            termination__min_trajectory_steps=1,
            termination__max_trajectory_steps=None,
            extensions__reward_stop=rule,
        )
        agent = make_agent(task, cfg, learner=line_learner(drift=-1.0))
        agent.threshold = 0.3
        _, records = Collector(task, task.make_env(), agent).collect(10, 0)
        lengths[rule] = [(r.stop_reason, r.length) for r in records]
    assert lengths["not-after-reward"] == lengths["paper"]
    assert lengths["paper"][0] == ("known", 2)


def test_known_start_still_spends_min_steps():
    # Every state is below the threshold: each trajectory runs exactly min_trajectory_steps.
    task = LineTask(pool=[-0.9])
    cfg = agent_config(
        exploration__epsilon=0.0, termination__min_trajectory_steps=4, termination__max_trajectory_steps=None
    )
    agent = make_agent(task, cfg)
    agent.threshold = 10.0
    t, records = Collector(task, task.make_env(), agent).collect(22, 0)
    assert [r.length for r in records] == [4, 4, 4, 4, 4, 2]
    assert [r.stop_reason for r in records] == ["known"] * 5 + ["budget"]


def test_horizon_and_terminal_flags():
    task = LineTask(horizon=7, pool=[0.0])
    agent = make_agent(
        task,
        agent_config(
            termination__rule="horizon", exploration__epsilon=0.0, termination__max_trajectory_steps=None
        ),
    )
    t, records = Collector(task, task.make_env(), agent).collect(14, 0)
    assert [r.stop_reason for r in records] == ["horizon", "horizon"]
    assert t.timeouts[[6, 13]].all() and not t.terminals.any()

    task = LineTask(horizon=100, terminal_x=0.25, pool=[0.0])
    agent = make_agent(
        task,
        agent_config(
            termination__rule="horizon", exploration__epsilon=0.0, termination__max_trajectory_steps=None
        ),
    )
    t, records = Collector(task, task.make_env(), agent).collect(10, 0)
    assert records[0].stop_reason == "terminal" and records[0].length == 3
    assert t.terminals[2] and not t.timeouts[2]


@pytest.mark.parametrize("epsilon", [0.0, 0.3, 1.0])
def test_epsilon_mixes_uncertain_and_policy_actions(epsilon):
    # Policy action is +0.5 (drift 0.5); the most uncertain candidate is +1.0.
    task = LineTask(horizon=10_000, pool=[-1000.0])
    cfg = agent_config(
        exploration__epsilon=epsilon,
        termination__rule="horizon",
        termination__max_trajectory_steps=None,
        exploration__num_action_samples=9,
    )
    agent = make_agent(task, cfg, learner=line_learner(drift=0.5))
    t, records = Collector(task, task.make_env(), agent).collect(2000, 0)
    explored = np.isclose(t.actions[:, 0], 1.0)
    assert np.all(explored | np.isclose(t.actions[:, 0], 0.5))
    assert explored.mean() == pytest.approx(epsilon, abs=0.04)
    assert records[0].explored_steps == explored.sum()


def test_policy_and_random_exploration():
    task = LineTask(horizon=10_000, pool=[0.0])
    long_runs = dict(termination__rule="horizon", termination__max_trajectory_steps=None)
    agent = make_agent(task, agent_config(exploration__rule="random", **long_runs))
    t, _ = Collector(task, task.make_env(), agent).collect(500, 0)
    assert t.actions.min() >= -1 and t.actions.max() <= 1 and t.actions.std() > 0.4
    agent = make_agent(
        task, agent_config(exploration__rule="policy", **long_runs), learner=line_learner(drift=0.25)
    )
    t, _ = Collector(task, task.make_env(), agent).collect(50, 0)
    assert np.allclose(t.actions, 0.25)


def test_same_seed_same_collection():
    task = LineTask(horizon=30)
    cfg = agent_config(start__rule="random", exploration__epsilon=0.5, exploration__num_action_samples=8)
    runs = []
    for _ in range(2):
        agent = make_agent(task, cfg, seed=11)
        agent.fit_threshold()
        runs.append(Collector(task, task.make_env(), agent).collect(120, 0)[0])
    assert np.array_equal(runs[0].observations, runs[1].observations)
    assert np.array_equal(runs[0].actions, runs[1].actions)


def test_threshold_uses_only_the_agents_buffer():
    task = LineTask(pool=np.linspace(-1, 0, 11))  # the agent's data: x in [-1, 0]
    agent = make_agent(task, agent_config(termination__threshold_percentile=99.99))
    # the 99.99th percentile of the agent's data (x in [-1, 0]) is just below its maximum, 0
    assert agent.fit_threshold() == pytest.approx(0.0, abs=1e-3)


def test_ask_tell_refit_moves_observed_transitions_into_the_buffer():
    task = LineTask(pool=[0.0])
    agent = make_agent(task, agent_config())
    before = agent.buffer.size
    obs = np.array([0.0], np.float32)
    for i in range(3):
        nxt = obs + 0.1
        agent.observe(obs, agent.propose_action(obs), 0.0, nxt, terminal=False, timeout=(i == 2))
        obs = nxt
    stats = agent.refit(model_steps=0)
    assert stats["new_transitions"] == 3 and agent.buffer.size == before + 3
    assert agent.buffer.timeouts[agent.buffer.size - 1]
    assert agent.buffer.recent_start == before


def test_an_agent_without_data_knows_nothing_and_fits_nothing():
    task = LineTask(horizon=30)
    empty = task.offline_dataset().select(np.zeros(41, bool))
    agent = ActiveAgent(
        agent_config(termination__max_trajectory_steps=None),
        line_learner(),
        LEARNER_STATE,
        line_model(),
        MODEL_STATE,
        ReplayBuffer.from_transitions(empty, extra_capacity=100),
        seed=0,
    )
    assert agent.fit_threshold() == float("-inf")
    # the fake model's `fit` raises: with nothing observed, refit must not sample the empty buffer
    assert agent.refit(model_steps=5, learner_steps=5) == {"new_transitions": 0, "threshold": float("-inf")}
    t, records = Collector(task, task.make_env(), agent).collect(100, first_episode_id=0)
    assert len(t) == 100 and {r.stop_reason for r in records} <= {"horizon", "budget"}


class RestAtQuarter(LineTask):
    """A line task whose 'at rest' candidates all sit at x = 0.25 (stands in for zeroed velocities)."""

    def at_rest(self, sim_states, observations):
        return np.full_like(sim_states, 0.25), np.full_like(observations, 0.25)


@pytest.mark.parametrize("start", ["active", "random"])
def test_start_at_rest_scores_and_starts_the_candidates_at_rest(start):
    task = RestAtQuarter()
    agent = make_agent(task, agent_config(start__rule=start, extensions__start_at_rest=True))
    t, records = Collector(task, task.make_env(), agent).collect(60, 0)
    assert records and all(r.start_observation == [0.25] for r in records)
    assert all(r.candidates_max_uncertainty == pytest.approx(r.start_uncertainty) for r in records)
    plain = make_agent(task, agent_config(start__rule=start))
    _, records = Collector(task, task.make_env(), plain).collect(60, 0)
    assert any(r.start_observation != [0.25] for r in records)


class RandomResetLineEnv(LineEnv):
    """A line whose own reset (rho) draws x uniformly from [-0.2, 0.2], inside the pool's [-1, 1]."""

    def reset(self, *, seed=None, options=None):
        gym.Env.reset(self, seed=seed)
        return self.reset_to(np.array([self.np_random.uniform(-0.2, 0.2)]))


class RandomResetLineTask(LineTask):
    def make_env(self, seed=None):
        return RandomResetLineEnv(self.horizon, self.terminal_x)


@pytest.mark.parametrize("start", ["active", "random"])
def test_rho_candidates_are_the_environments_own_resets(start):
    task = RandomResetLineTask()
    agent = make_agent(
        task, agent_config(start__rule=start, extensions__candidates="rho", start__num_candidates=5)
    )
    t, records = Collector(task, task.make_env(), agent).collect(60, 0)
    assert len(t) == 60 and records  # the resets cost no budget
    assert all(-0.2 <= r.start_observation[0] <= 0.2 for r in records)
    picked_max = [r.start_uncertainty == pytest.approx(r.candidates_max_uncertainty) for r in records]
    assert all(picked_max) if start == "active" else not all(picked_max)
    # from rho-hat (the pool, [-1, 1]) the active choice starts outside rho's range
    agent = make_agent(task, agent_config(start__rule=start))
    _, records = Collector(task, task.make_env(), agent).collect(60, 0)
    assert any(abs(r.start_observation[0]) > 0.2 for r in records)


def test_a_rho_start_fraction_mixes_env_resets_into_the_chosen_starts():
    task = RandomResetLineTask()

    def starts(fraction):
        config = agent_config(
            start__rule="active",
            extensions__rho_start_fraction=fraction,
            termination__max_trajectory_steps=10,
            termination__min_trajectory_steps=10,
        )
        agent = make_agent(task, config)
        t, records = Collector(task, task.make_env(), agent).collect(400, 0)
        assert len(t) == 400  # the resets cost no budget beyond the steps taken
        return records

    for r in starts(1.0):  # every start is the env's own reset: no candidates scored
        assert r.candidates_max_uncertainty is None and -0.2 <= r.start_observation[0] <= 0.2
    assert all(r.candidates_max_uncertainty is not None for r in starts(0.0))
    mixed = starts(0.5)
    from_rho = [r.candidates_max_uncertainty is None for r in mixed]
    assert 0.2 < np.mean(from_rho) < 0.8
    chosen = [r for r, rho in zip(mixed, from_rho, strict=True) if not rho]
    assert all(r.start_uncertainty == pytest.approx(r.candidates_max_uncertainty) for r in chosen)


def test_start_at_rest_on_a_task_without_velocities_names_the_task():
    task = LineTask()
    agent = make_agent(task, agent_config(start__rule="active", extensions__start_at_rest=True))
    with pytest.raises(NotImplementedError, match="'line'"):
        Collector(task, task.make_env(), agent).collect(10, 0)


@pytest.mark.parametrize(
    "bad",
    [
        dict(exploration__epsilon=1.5),
        dict(exploration__epsilon=-0.1),
        dict(start__rule="nowhere"),
        dict(exploration__rule="psychic"),
        dict(termination__min_trajectory_steps=0),
        dict(termination__max_trajectory_steps=3, termination__min_trajectory_steps=5),
        dict(start__rule="rho", extensions__start_at_rest=True),
        dict(extensions__candidates="rho-tilde"),
        dict(start__rule="reach", extensions__candidates="rho"),
        dict(extensions__rho_start_fraction=1.5),
        dict(extensions__rho_start_fraction=-0.1),
        dict(start__rule="rho", extensions__rho_start_fraction=0.5),
        dict(termination__threshold_percentile=0.0),
        dict(termination__threshold_percentile=100.0),
        dict(start__num_candidates=0),
        dict(exploration__num_action_samples=0),
        dict(exploration__noise_scale=-1.0),
        dict(termination__rule="horizon", extensions__reward_stop="not-on-reward"),
        dict(extensions__reward_stop="sometimes"),
        dict(termination__threshold_sample_size=0),
    ],
)
def test_bad_agent_config_is_rejected(bad):
    with pytest.raises(ValueError):
        agent_config(**bad)


def test_nonpositive_budget_is_rejected():
    task = LineTask()
    agent = make_agent(task, agent_config())
    with pytest.raises(ValueError, match="budget"):
        Collector(task, task.make_env(), agent).collect(0, 0)


def test_interleave_hands_each_row_once_and_the_policy_changes_within_the_collection():
    task = LineTask(horizon=8)
    agent = make_agent(task, agent_config(start__rule="rho", exploration__rule="policy",
                                          termination__rule="horizon"))
    handed, gains = [], [0.5, -0.5, 0.25]

    def train(rows, collected):  # a stand-in learner: each call sets the next gain
        handed.append((rows, collected))
        gain = jnp.asarray(gains[len(handed) - 1])
        agent.state = dataclasses.replace(agent.state, learner_state={"gain": gain})

    t, records = Collector(task, task.make_env(), agent).collect(23, first_episode_id=4,
                                                                 interleave=Interleave(10, train))
    assert [c for _, c in handed] == [10, 20, 23]  # every 10 steps, and at the end of the budget
    for field in ("observations", "actions", "rewards", "terminals", "timeouts", "episode_ids", "sim_states"):
        joined = np.concatenate([getattr(r, field) for r, _ in handed])
        assert np.array_equal(joined, getattr(t, field)), field
    check_flags(t, records)
    # the actions follow the gain set by the last call before them (the policy pushes with the gain)
    assert np.allclose(t.actions[:, 0], np.repeat([1.0, 0.5, -0.5], [10, 10, 3]))
    with pytest.raises(ValueError, match="interleave.every"):
        Collector(task, task.make_env(), agent).collect(5, 0, interleave=Interleave(0, train))
