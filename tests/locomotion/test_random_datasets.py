"""The random-policy datasets: sizes, action statistics, episode structure, stored sim states."""

from __future__ import annotations

import numpy as np
import pytest

from activerl.datasets import minari_io
from activerl.tasks.locomotion import episode_returns
from activerl.tasks.locomotion_env import ENVS
from activerl.tasks.locomotion_generator import generate_locomotion

from .conftest import SIZES


@pytest.mark.parametrize("env", list(ENVS))
def test_random_dataset_statistics(env, random_task):
    task = random_task(env)
    t = task.full_dataset(progress=False)
    spec = ENVS[env]
    assert len(t) == SIZES[env] and t.obs_dim == spec.obs_dim and t.act_dim == spec.act_dim
    assert t.sim_states.shape == (len(t), spec.nq + spec.nv) and t.sim_states.dtype == np.float64

    # Uniform random actions on [-1, 1]: mean 0, std 1/sqrt(3).
    assert t.actions.min() >= -1.0 and t.actions.max() <= 1.0
    assert np.all(np.abs(t.actions.mean(0)) < 0.06), t.actions.mean(0)
    np.testing.assert_allclose(t.actions.std(0), 1 / np.sqrt(3), atol=0.03)

    # Episodes: a chain each, ended by exactly one terminal or time-out on their last row.
    ids = t.episode_ids
    last = np.concatenate([ids[1:] != ids[:-1], [True]])
    np.testing.assert_array_equal(t.terminals | t.timeouts, last)
    assert not np.any(t.terminals & t.timeouts)
    inner = ~last[:-1]
    np.testing.assert_array_equal(t.next_observations[:-1][inner], t.observations[1:][inner])
    lengths = np.diff(np.flatnonzero(np.concatenate([[True], last])))
    if env == "halfcheetah":  # never terminates: 1000-step episodes, the last one cut to size
        assert not t.terminals.any()
        assert np.all(lengths[:-1] == 1000) and lengths[-1] == SIZES[env] % 1000
    else:  # random actions make Hopper / Walker2d fall within tens of steps
        assert t.terminals[:-1][last[:-1]].all()
        assert 5 < lengths[:-1].mean() < 60, lengths.mean()

    # The observation is concat(qpos[1:], qvel), velocities clipped to +-10 for hopper / walker2d.
    qvel = t.sim_states[:, spec.nq:]
    if spec.velocity_clip is not None:
        qvel = np.clip(qvel, -spec.velocity_clip, spec.velocity_clip)
    expected = np.concatenate([t.sim_states[:, 1:spec.nq], qvel], 1).astype(np.float32)
    np.testing.assert_array_equal(t.observations, expected)

    # Random returns near D4RL's random reference (HalfCheetah: ~ -280; the others: small).
    returns = episode_returns(t)[:-1]
    if env == "halfcheetah":
        assert -450 < returns.mean() < -150, returns
    else:
        assert -30 < returns.mean() < 60, returns.mean()

    # Stored as a Minari dataset with its metadata.
    meta = minari_io.read_sidecar(task.full_dataset_id, task.data_root)
    assert meta["nq"] == spec.nq and meta["metadata"]["level"] == "random"
    assert meta["metadata"]["gym_id"] == spec.gym_id


def test_generator_is_seeded():
    a = generate_locomotion("hopper", None, 300, seed=3, n_envs=2)
    b = generate_locomotion("hopper", None, 300, seed=3, n_envs=2)
    c = generate_locomotion("hopper", None, 300, seed=4, n_envs=2)
    assert minari_io.transitions_digest(a) == minari_io.transitions_digest(b)
    assert not np.array_equal(a.actions, c.actions)


def test_changed_generator_settings_are_refused(random_task):
    from activerl.tasks.dataset_store import check_metadata

    task = random_task("hopper")
    task.full_dataset(progress=False)
    with pytest.raises(ValueError, match="metadata.n_envs.*delete"):
        check_metadata(task.full_dataset_id, task.data_root, {"n_envs": 3}, task.name)


def test_flat_cache_matches_minari_and_is_rebuilt_when_stale(random_task):
    from activerl.tasks.dataset_store import FLAT_CACHE, read_dataset

    task = random_task("hopper")
    task.full_dataset(progress=False)
    flat = minari_io.dataset_path(task.full_dataset_id, task.data_root) / FLAT_CACHE
    assert flat.is_file()
    from_minari = minari_io.read_minari(task.full_dataset_id, task.data_root)
    cached = read_dataset(task.full_dataset_id, task.data_root)
    assert cached.source == str(flat)
    assert minari_io.transitions_digest(cached) == minari_io.transitions_digest(from_minari)
    # A flat file that no longer matches the Minari data is not used, and is rewritten.
    with np.load(flat) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["rewards"] = arrays["rewards"] + 1.0
    np.savez(flat, **arrays)
    again = read_dataset(task.full_dataset_id, task.data_root)
    np.testing.assert_array_equal(again.rewards, from_minari.rewards)
    assert read_dataset(task.full_dataset_id, task.data_root).source == str(flat)
