"""The antmaze tasks: D4RL's six names and their 30% subsamples, the family's IQL preset, the
generated data's store and subsample, and what a wrong dataset or maze stops with."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from activerl.experiment.config import make_config
from activerl.tasks import antmaze as antmaze_task
from activerl.tasks import antmaze_generator, get_task, task_names
from activerl.tasks.antmaze_env import GOAL_RADIUS
from tests.tasks.ant_helpers import tiny_walker_policy


def test_the_six_datasets_and_their_subsamples_are_tasks():
    names = [n for n in task_names() if n.startswith("antmaze-")]
    assert sorted(names) == sorted([*antmaze_task.DATASETS, *(f"{d}-30" for d in antmaze_task.DATASETS)])
    for name in names:
        task = get_task(name)
        assert task.maze == antmaze_task.DATASETS[task.dataset][0]
        assert task.make_env().maze == task.maze  # the registered env is the task's
        assert task.horizon == (700 if task.maze == "umaze" else 1000)
    with pytest.raises(ValueError, match="unknown antmaze dataset"):
        antmaze_task.AntMazeTask("antmaze-huge-play")


def test_the_family_preset_runs_iql_with_its_antmaze_settings():
    cfg = make_config("antmaze-medium-play-30", "active")
    lc = cfg.learner_config
    assert cfg.learner == "iql" and cfg.epochs == 8 and cfg.steps_per_epoch == 5000
    assert (lc.expectile, lc.temperature, lc.reward_shift, lc.reward_scale) == (0.9, 10.0, -1.0, 1.0)
    assert (cfg.agent.exploration.epsilon, cfg.agent.exploration.noise_scale) == (0.3, 0.0)
    assert cfg.model_config.hidden == 512


@pytest.fixture()
def tiny_task(tmp_path, monkeypatch):
    """antmaze-umaze-diverse-30 on 400 rows of 20-step episodes driven by a random walker."""
    monkeypatch.setattr(antmaze_task, "generate_antmaze",
                        functools.partial(antmaze_generator.generate_antmaze, policy=tiny_walker_policy(),
                                          horizon=20))
    monkeypatch.setattr("activerl.tasks.behavior_policy.read_shipped_info",
                        lambda name: {"weights_sha256": "test"})
    return antmaze_task.AntMazeTask("antmaze-umaze-diverse", subsample=True, num_samples=400, seed=2,
                                    data_root=tmp_path)


def test_generated_data_is_stored_relabelled_and_subsampled(tiny_task):
    full = tiny_task.full_dataset(progress=False)
    assert len(full) == 400 and full.sim_states.shape == (400, 29)
    goal = tiny_task.make_env().goal_xy
    hit = np.hypot(*(full.next_observations[:, :2].astype(np.float64) - goal).T) <= GOAL_RADIUS
    np.testing.assert_array_equal(full.rewards, hit.astype(np.float32))
    sub = tiny_task.offline_dataset(progress=False)
    episodes = np.unique(full.episode_ids)
    assert len(np.unique(sub.episode_ids)) == round(0.3 * len(episodes))
    for e in np.unique(sub.episode_ids):  # whole episodes
        assert (sub.episode_ids == e).sum() == (full.episode_ids == e).sum()
    # Read back from the store, the same rows.
    again = antmaze_task.AntMazeTask("antmaze-umaze-diverse", True, num_samples=400, seed=2,
                                     data_root=tiny_task.data_root)
    np.testing.assert_array_equal(again.offline_dataset(progress=False).observations, sub.observations)
    # rho-hat is the full data's states, each one a start the env takes exactly.
    env = tiny_task.make_env()
    sims, obs = tiny_task.candidate_states(np.random.default_rng(0), 3)
    for s, o in zip(sims, obs, strict=True):
        np.testing.assert_allclose(env.reset_to(s)[0], o, atol=1e-6)


def test_a_dataset_of_another_layout_is_refused_before_any_work(tiny_task):
    full = tiny_task.full_dataset(progress=False)
    wrong = full.select(np.arange(len(full)))
    object.__setattr__(wrong, "observations", wrong.observations[:, :27])
    with pytest.raises(ValueError, match=r"antmaze-umaze-diverse.*observes \(29,\).*--force"):
        tiny_task._checked(wrong, tiny_task.full_dataset_id)
