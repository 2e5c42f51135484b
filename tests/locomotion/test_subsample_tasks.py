"""The paper's -30 tasks: a seeded 30% of whole episodes; rho-hat is the full dataset."""

from __future__ import annotations

import numpy as np
import pytest

from activerl.datasets.transforms import subsample_episodes
from activerl.tasks import get_task, task_names
from activerl.tasks.locomotion import D4RL_REFERENCE_RETURNS


def test_locomotion_tasks_are_registered():
    for env in D4RL_REFERENCE_RETURNS:
        for level in ("random", "medium"):
            assert {f"{env}-{level}", f"{env}-{level}-30"} <= set(task_names())
            task = get_task(f"{env}-{level}-30")
            assert task.family == "locomotion" and task.horizon == 1000
            low, high = D4RL_REFERENCE_RETURNS[env]
            np.testing.assert_allclose(task.normalized_score([low, high]), [0.0, 100.0])
            assert "d4rl" in task.reference_returns.source
    with pytest.raises(ValueError, match="unknown task 'hopper-expert'"):
        get_task("hopper-expert")


@pytest.mark.parametrize("env", ["hopper", "halfcheetah"])
def test_subsampled_task_keeps_whole_episodes(env, random_task):
    task = random_task(env, subsample=True)
    full = task.full_dataset(progress=False)
    sub = task.offline_dataset(progress=False)
    assert task.candidate_pool() is full
    full_ids, sub_ids = np.unique(full.episode_ids), np.unique(sub.episode_ids)
    assert len(sub_ids) == max(1, round(0.3 * len(full_ids)))
    for ep in sub_ids:  # every kept episode is whole and unchanged
        rows_full, rows_sub = full.episode_ids == ep, sub.episode_ids == ep
        np.testing.assert_array_equal(sub.observations[rows_sub], full.observations[rows_full])
        np.testing.assert_array_equal(sub.sim_states[rows_sub], full.sim_states[rows_full])
        assert (sub.terminals | sub.timeouts)[rows_sub][-1]

    # Seeded: a fresh task reads the same subsample back; another seed picks other episodes.
    again = get_task(task.name, num_samples=task.num_samples, seed=0).offline_dataset(progress=False)
    np.testing.assert_array_equal(again.episode_ids, sub.episode_ids)
    if len(full_ids) > 10:
        other = subsample_episodes(full, 0.3, seed=1)
        assert not np.array_equal(np.unique(other.episode_ids), sub_ids)
