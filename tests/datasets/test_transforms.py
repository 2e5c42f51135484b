"""prune_region and subsample_episodes semantics."""

from __future__ import annotations

import numpy as np
import pytest

from activerl.datasets.transforms import prune_region, subsample_episodes
from activerl.datasets.transitions import Transitions
from activerl.tasks import get_task


def _chain(xs_per_episode):
    """Episodes of 1-D positions: observation t = xs[t], next observation = xs[t + 1]."""
    obs, nxt, ids, timeouts = [], [], [], []
    for k, xs in enumerate(xs_per_episode):
        xs = np.asarray(xs, np.float32)
        obs.append(xs[:-1])
        nxt.append(xs[1:])
        ids.append(np.full(len(xs) - 1, k))
        to = np.zeros(len(xs) - 1, bool)
        to[-1] = True
        timeouts.append(to)
    n = sum(len(o) for o in obs)
    return Transitions(
        observations=np.concatenate(obs)[:, None], actions=np.zeros((n, 1), np.float32),
        rewards=np.zeros(n, np.float32), next_observations=np.concatenate(nxt)[:, None],
        terminals=np.zeros(n, bool), timeouts=np.concatenate(timeouts),
        episode_ids=np.concatenate(ids).astype(np.int64),
        sim_states=np.concatenate(obs)[:, None].astype(float))


def inside(o):
    return o[:, 0] > 10


def test_prune_semantics_by_hand():
    t = _chain([
        [0, 1, 2, 3],  # never enters: kept whole
        [11, 1, 2],  # starts inside: dropped
        [0, 5, 12, 6, 7],  # enters at its 2nd transition (5 -> 12): only 0 -> 5 is kept, as a time-out
        [0, 20],  # its first next state is inside: nothing left, dropped
        [1, 2, 3, 15],  # enters on its last transition
    ])
    p = prune_region(t, inside)
    assert p.observations[:, 0].tolist() == [0, 1, 2, 0, 1, 2]
    assert p.next_observations[:, 0].tolist() == [1, 2, 3, 5, 2, 3]
    assert p.episode_ids.tolist() == [0, 0, 0, 2, 4, 4]
    assert p.timeouts.tolist() == [False, False, True, True, False, True]
    assert p.sim_states[:, 0].tolist() == p.observations[:, 0].tolist()


def test_prune_errors_when_nothing_is_left():
    t = _chain([[11, 12], [13, 14]])
    with pytest.raises(ValueError, match="leaves no data"):
        prune_region(t, inside, region_name="everything")


def test_prune_generated_data(medium_stream):
    task = get_task("maze2d-medium-easy")
    t = medium_stream
    p = prune_region(t, task.inside_region)
    assert 0 < len(p) < len(t)
    assert not task.inside_region(p.observations).any()
    assert not task.inside_region(p.next_observations).any()
    # every kept episode is a prefix of its source episode, cut before the first contact
    touch = task.inside_region(t.observations) | task.inside_region(t.next_observations)
    for ep in np.unique(t.episode_ids):
        rows = np.flatnonzero(t.episode_ids == ep)
        hits = np.flatnonzero(touch[rows])
        kept = np.flatnonzero(p.episode_ids == ep)
        expected = len(rows) if len(hits) == 0 else int(hits[0])
        assert len(kept) == expected
        if expected:
            np.testing.assert_array_equal(p.observations[kept], t.observations[rows[:expected]])
            assert p.timeouts[kept[-1]] and not p.timeouts[kept[:-1]].any()
    starts_inside = [ep for ep in np.unique(t.episode_ids)
                     if task.inside_region(t.observations[t.episode_ids == ep][:1])[0]]
    assert not np.isin(p.episode_ids, starts_inside).any()


def test_subsample_whole_episodes_seeded(medium_stream):
    t = medium_stream
    a = subsample_episodes(t, 0.3, seed=5)
    b = subsample_episodes(t, 0.3, seed=5)
    c = subsample_episodes(t, 0.3, seed=6)
    n_eps = len(np.unique(t.episode_ids))
    kept = np.unique(a.episode_ids)
    assert len(kept) == round(0.3 * n_eps)
    np.testing.assert_array_equal(a.observations, b.observations)
    assert not np.array_equal(np.unique(c.episode_ids), kept)
    for ep in kept:  # whole episodes, in order
        np.testing.assert_array_equal(a.observations[a.episode_ids == ep],
                                      t.observations[t.episode_ids == ep])
    assert np.all(np.diff(a.episode_ids) >= 0)
    assert len(np.unique(subsample_episodes(t, 1.0, seed=0).episode_ids)) == n_eps
    with pytest.raises(ValueError, match="fraction"):
        subsample_episodes(t, 0.0, seed=0)
