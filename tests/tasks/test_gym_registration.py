"""Every task is a registered Gymnasium env that passes `check_env` and names its Minari dataset."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import activerl  # noqa: F401  (registers the envs, as a user's import would)
from activerl.datasets import minari_io
from activerl.datasets.cache import minari_root
from activerl.tasks import get_task, gym_id, task_names

# Gymnasium's own MuJoCo envs warn the same: their observation spaces are unbounded too.
UNBOUNDED_OBSERVATIONS = "A Box observation space m"


def test_every_task_is_registered_with_its_dataset_id():
    names = task_names()
    assert len(names) == 40
    for name in names:
        spec = gym.spec(gym_id(name))
        assert spec.id == f"activerl/{name}-v0"
        task = get_task(name)
        assert spec.kwargs["minari_dataset_id"] == task.dataset_id  # what the dataset store writes
        assert spec.max_episode_steps is None  # the env truncates at its horizon itself


@pytest.mark.parametrize("name", ["maze2d-large-hard", "hopper-medium-30", "halfcheetah-random",
                                  "roundabout"])
def test_gym_make_steps_as_make_env(name):
    task = get_task(name)
    env, own = gym.make(gym_id(name)), task.make_env()
    assert type(env.unwrapped) is type(own) and env.unwrapped.horizon == own.horizon == task.horizon
    assert env.unwrapped.minari_dataset_id == task.dataset_id
    assert env.observation_space == own.observation_space and env.action_space == own.action_space
    obs, _ = env.reset(seed=3)
    np.testing.assert_array_equal(obs, own.reset(seed=3)[0])
    actions = np.random.default_rng(0).uniform(-1, 1, (20, task.act_dim)).astype(np.float32)
    for a in actions:
        got, want = env.step(a), own.step(a)
        np.testing.assert_array_equal(got[0], want[0])
        assert got[1:4] == want[1:4]
        if got[2] or got[3]:
            break
    other, _ = env.reset(seed=4)
    assert not np.array_equal(other, own.reset(seed=3)[0])


def test_gym_make_truncates_at_the_horizon():
    env = gym.make(gym_id("maze2d-umaze"))
    env.reset(seed=0)
    truncations = [env.step(np.zeros(2, np.float32))[3] for _ in range(300)]
    assert truncations == [False] * 299 + [True]


@pytest.mark.parametrize("name", ["maze2d-medium-easy", "walker2d-medium-30", "roundabout"])
def test_check_env_passes(name):
    env = gym.make(gym_id(name)).unwrapped
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env)
    others = [str(w.message) for w in caught if UNBOUNDED_OBSERVATIONS not in str(w.message)]
    assert others == []


def test_minari_loads_the_dataset_the_spec_names(tmp_path, monkeypatch):
    # A Gymnasium + Minari user's own calls, with a small default-size dataset made by activerl.
    from activerl.tasks import maze2d

    monkeypatch.setenv("ACTIVERL_DATA_DIR", str(tmp_path))
    monkeypatch.setitem(maze2d.DATASET_SIZES, "umaze", 3000)
    task = get_task("maze2d-umaze-easy")
    data = task.offline_dataset(progress=False)
    dataset_id = gym.spec(gym_id(task.name)).kwargs["minari_dataset_id"]
    assert minari_io.dataset_exists(dataset_id, minari_root())

    import minari

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))  # as the registry says
    ds = minari.load_dataset(dataset_id)
    assert ds.total_steps == len(data)
    ep = next(ds.iterate_episodes())
    n = len(ep.actions)
    np.testing.assert_array_equal(ep.observations[:-1], data.observations[:n])
    np.testing.assert_array_equal(ep.actions, data.actions[:n])
    env = ds.recover_environment()
    env.reset(seed=0)
    assert env.step(ep.actions[0])[0].shape == (4,)
