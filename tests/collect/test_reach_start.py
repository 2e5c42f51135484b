"""The "reach" start rule: reset from rho, travel to a state of the chosen cluster, then explore,
all inside the exact budget."""

import numpy as np
import pytest

from activerl.collect import ActiveAgent, Collector
from activerl.collect.start_clusters import StartClusters
from activerl.datasets.replay_buffer import ReplayBuffer
from tests.collect.fakes import LEARNER_STATE, MODEL_STATE, LineTask, agent_config, line_learner, line_model
from tests.collect.test_collector import check_flags


class LineGoalPolicy:
    """Heads straight for the target, 0.1 per step at `speed` 1 (0: stands still)."""

    def __init__(self, speed=1.0):
        self.speed = speed

    def goal_of(self, obs):
        return np.asarray(obs, np.float32)

    def action(self, obs, target):
        step = self.speed * 10.0 * (np.asarray(target) - np.asarray(obs))
        return np.clip(step, -1.0, 1.0).astype(np.float32)


# The line's states in two clusters: x <= 0 and x > 0.
STATES = np.linspace(-1, 1, 41, dtype=np.float32)[:, None]
CLUSTERS = StartClusters(STATES, (STATES[:, 0] > 0).astype(np.int64), np.zeros(1), np.ones(1))
REACH = dict(
    start__rule="reach",
    exploration__epsilon=0.0,
    termination__min_trajectory_steps=3,
    termination__max_trajectory_steps=12,
    start__reach_tolerance=0.01,
    start__reach_max_steps=30,
    termination__threshold_percentile=50.0,
    exploration__num_action_samples=8,
)


def make_agent(task, goal_policy=None, seed=0, **overrides):
    buffer = ReplayBuffer.from_transitions(task.offline_dataset(), extra_capacity=10_000)
    agent = ActiveAgent(
        agent_config(**{**REACH, **overrides}),
        line_learner(drift=-0.5),
        LEARNER_STATE,
        line_model(),
        MODEL_STATE,
        buffer,
        seed=seed,
        goal_policy=goal_policy or LineGoalPolicy(),
        clusters=CLUSTERS,
    )
    agent.fit_threshold()
    return agent


@pytest.mark.parametrize("budget", [1, 2, 7, 31, 100, 257])
def test_reach_spends_the_budget_exactly_and_travels_to_the_chosen_cluster(budget):
    task = LineTask(horizon=50)
    env = task.make_env()
    goal_policy = LineGoalPolicy()
    t, records = Collector(task, env, make_agent(task, goal_policy)).collect(budget, first_episode_id=3)
    assert len(t) == budget and sum(r.length for r in records) == budget
    assert env.resets == len(records)
    check_flags(t, records)
    starts = np.concatenate([[0], np.cumsum([r.length for r in records])[:-1]])
    for r, s in zip(records, starts, strict=True):
        assert t.observations[s, 0] == 0.0  # every trajectory began with rho's reset (x = 0)
        # the cluster is that of the most uncertain candidate (uncertainty = x), the target one of its states
        assert r.travel_cluster == CLUSTERS.cluster_of(np.array([r.candidates_max_uncertainty]))
        assert CLUSTERS.labels[np.flatnonzero(STATES[:, 0] == r.travel_target[0])[0]] == r.travel_cluster
        travel = slice(s, s + r.travel_steps)
        expected = [goal_policy.action(o, r.travel_target) for o in t.observations[travel]]
        assert np.allclose(t.actions[travel], np.reshape(expected, (-1, 1)))
        assert np.allclose(t.actions[s + r.travel_steps : s + r.length], -0.5)  # then pi (epsilon 0)
        assert r.explored_steps == 0 and r.length - r.travel_steps <= 12
        if r.length > r.travel_steps:  # exploration began: travel arrived (it is fast enough here)
            assert r.travel_reached
            assert abs(t.observations[s + r.travel_steps, 0] - r.travel_target[0]) <= 0.01
    if budget >= 31:
        assert records[0].travel_steps > 0 and records[0].travel_reached


def test_travel_cap_then_exploration():
    task = LineTask(horizon=50)
    agent = make_agent(task, LineGoalPolicy(speed=0.0), start__reach_max_steps=4, exploration__epsilon=1.0)
    t, records = Collector(task, task.make_env(), agent).collect(60, 0)
    for r in records[:-1]:
        assert r.travel_steps == 4 and r.travel_reached is False
        assert r.explored_steps == r.length - 4 >= 3  # exploration (all explored at epsilon 1) after the cap
    assert sum(r.length for r in records) == 60


def test_the_episode_can_end_during_travel():
    task = LineTask(horizon=3)
    t, records = Collector(task, task.make_env(), make_agent(task, LineGoalPolicy(speed=0.0))).collect(10, 0)
    assert [r.length for r in records] == [3, 3, 3, 1]
    assert [r.stop_reason for r in records] == ["horizon"] * 3 + ["budget"]
    assert all(r.travel_steps == r.length and r.explored_steps == 0 for r in records)


def test_reach_collection_is_seeded():
    task = LineTask(horizon=40)
    a, b = (
        Collector(task, task.make_env(), make_agent(task, seed=5, exploration__epsilon=0.5)).collect(90, 0)
        for _ in range(2)
    )
    assert np.array_equal(a[0].observations, b[0].observations)
    assert [r.travel_target for r in a[1]] == [r.travel_target for r in b[1]]


def test_reach_needs_a_goal_policy_and_clusters():
    task = LineTask()
    buffer = ReplayBuffer.from_transitions(task.offline_dataset())
    with pytest.raises(ValueError, match="goal_policy"):
        ActiveAgent(
            agent_config(start__rule="reach"),
            line_learner(),
            LEARNER_STATE,
            line_model(),
            MODEL_STATE,
            buffer,
            seed=0,
            clusters=CLUSTERS,
        )
    with pytest.raises(ValueError, match="reach_max_steps"):
        agent_config(start__reach_max_steps=-1)
    with pytest.raises(ValueError, match="reach_tolerance"):
        agent_config(start__reach_tolerance=-0.1)


@pytest.mark.parametrize("threshold, travels", [(0.5, True), (-0.5, False)])
def test_travel_only_from_known_skips_the_travel_from_an_unknown_reset(threshold, travels):
    # rho's reset is x = 0, whose uncertainty is 0: known under a threshold of 0.5, unknown under -0.5
    task = LineTask(horizon=50)
    agent = make_agent(task, extensions__travel_only_from_known=True)
    agent.threshold = threshold
    t, records = Collector(task, task.make_env(), agent).collect(40, 0)
    assert len(t) == 40 and sum(r.length for r in records) == 40
    for r in records:
        assert (r.travel_target is not None) == travels
        assert (r.candidates_max_uncertainty is not None) == travels  # no candidates drawn without travel
        if not travels:
            assert r.travel_steps == 0 and r.travel_reached is None
            assert np.allclose(t.actions[: r.length], -0.5)  # pi from the reset at once (epsilon 0)
    if travels:
        assert records[0].travel_steps > 0


def test_travel_only_from_known_needs_the_reach_start():
    with pytest.raises(ValueError, match="travel_only_from_known"):
        agent_config(start__rule="active", extensions__travel_only_from_known=True)
