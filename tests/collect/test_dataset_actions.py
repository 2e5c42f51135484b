"""Exploration rule "dataset": the offline action at the nearest offline state, nearness in the
data's standardised coordinates, on every step; an agent without the lookup is refused."""

import numpy as np
import pytest

from activerl.collect.agent import ActiveAgent
from activerl.collect.collector import Collector
from activerl.collect.dataset_actions import DatasetActions
from activerl.datasets.replay_buffer import ReplayBuffer
from activerl.datasets.transitions import DataSpec, Transitions
from activerl.experiment.methods import get_method
from tests.collect.fakes import LEARNER_STATE, MODEL_STATE, LineTask, agent_config, line_learner, line_model


def _data(obs, actions):
    obs, actions = np.asarray(obs, np.float32), np.asarray(actions, np.float32)
    n = len(obs)
    return Transitions(obs, actions, np.zeros(n, np.float32), obs, np.zeros(n, bool), np.ones(n, bool),
                       np.arange(n), sim_states=obs.astype(np.float64))


def test_nearest_is_measured_in_standardised_coordinates():
    # x spans 0..1000, y 0..1: raw distance would be all x; standardised, y counts as much.
    data = _data([[0.0, 0.0], [1000.0, 0.0], [0.0, 1.0], [1000.0, 1.0]], [[-1.0], [-0.5], [0.5], [1.0]])
    lookup = DatasetActions(data, DataSpec.from_transitions(data))
    assert lookup.nearest([100.0, 0.9]) == 2  # raw: row 0 (100 away in x); standardised: row 2
    np.testing.assert_array_equal(lookup.action([900.0, 0.1]), [-0.5])
    with pytest.raises(ValueError, match="needs offline data"):
        DatasetActions(data.select(np.zeros(0, np.int64)), DataSpec.from_transitions(data))


def test_the_agent_replays_the_nearest_offline_action_on_every_step():
    task = LineTask(horizon=10_000, pool=[-1.0, 0.0, 1.0])
    offline = task.offline_dataset()
    offline = Transitions(offline.observations, np.array([[0.9], [0.1], [-0.9]], np.float32), offline.rewards,
                          offline.next_observations, offline.terminals, offline.timeouts, offline.episode_ids,
                          sim_states=offline.sim_states)
    cfg = agent_config(exploration__rule="dataset", termination__rule="horizon",
                       termination__max_trajectory_steps=None)
    buffer = ReplayBuffer.from_transitions(offline, extra_capacity=1000)
    with pytest.raises(ValueError, match="needs `dataset_actions`"):
        ActiveAgent(cfg, line_learner(), LEARNER_STATE, line_model(), MODEL_STATE, buffer, seed=0)
    agent = ActiveAgent(cfg, line_learner(), LEARNER_STATE, line_model(), MODEL_STATE, buffer, seed=0,
                        dataset_actions=DatasetActions(offline, DataSpec.from_transitions(offline)))
    t, records = Collector(task, task.make_env(), agent).collect(60, 0)
    nearest = [int(np.argmin(np.abs(offline.observations[:, 0] - x))) for x in t.observations[:, 0]]
    assert len(set(nearest)) > 1  # the walk passes more than one data state
    expected = offline.actions[nearest]
    np.testing.assert_array_equal(t.actions, expected)
    assert sum(r.explored_steps for r in records) == len(t)  # every step is the rule's, as `random`'s
    assert get_method("A+O").exploration == "dataset" and get_method("A+O").start == "active"
