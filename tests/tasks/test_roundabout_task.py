"""The roundabout task: its generated expert data, the data's checks, rho-hat and its scores."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import activerl  # noqa: F401  (registers the envs)
from activerl.datasets import minari_io
from activerl.tasks import get_task, gym_id, normalized_score
from activerl.tasks import roundabout_generator as gen
from activerl.tasks.roundabout import ENV_KWARGS, RoundaboutTask
from activerl.tasks.roundabout_env import RING_RADII, RoundaboutDrivingEnv
from activerl.tasks.roundabout_expert import RouteExpert
from activerl.tasks.roundabout_state import STATE_DIM

SMALL = 900  # transitions: about 15 episodes


@pytest.fixture(scope="module")
def stored(tmp_path_factory):
    """A small dataset made and written by the task, and the task that made it."""
    task = RoundaboutTask(num_samples=SMALL, seed=0, data_root=tmp_path_factory.mktemp("data"))
    return task, task.full_dataset(progress=False)


def test_the_data_is_the_expert_to_the_north_and_east_exits(stored):
    task, t = stored
    assert len(t) == SMALL and t.sim_states.shape == (SMALL, STATE_DIM)
    meta = minari_io.read_sidecar(task.dataset_id, task.data_root)["metadata"]
    run = meta["episodes_run"]
    assert run["crash_fraction"] == 0.0 and set(run["outcomes"]) == {"north", "east"}
    assert run["episodes"] == t.episode_ids[-1] + 1
    # Alternating exits: episode 0 north (reward 0), episode 1 east (reward 1), ...; never west (5).
    returns = np.bincount(t.episode_ids, weights=t.rewards)
    complete = returns[:-1]  # the last episode is cut
    np.testing.assert_array_equal(complete, np.arange(len(complete)) % 2)
    assert not np.any(t.rewards == 5.0)
    ends = np.flatnonzero(t.terminals | t.timeouts)
    assert t.terminals[ends[:-1]].all() and t.timeouts[-1]  # exits terminate; the cut episode times out
    # Every episode starts on the south entry (highway-env's y points south).
    starts = t.observations[t.episode_starts()]
    assert np.all(starts[:, 1] > 40.0) and np.all(np.abs(starts[:, 0] - 2.0) < 1.0)


def test_a_stored_row_resets_to_its_observation_and_steps_to_the_next(stored):
    task, t = stored
    env = task.make_env()
    for i in (0, 37, 400, SMALL - 2):
        obs, _ = env.reset_to(t.sim_states[i])
        np.testing.assert_array_equal(obs, t.observations[i])
        np.testing.assert_array_equal(env.step(t.actions[i])[0], t.next_observations[i])


def test_the_dataset_reads_back_and_regenerates_identically(stored):
    task, t = stored
    again = RoundaboutTask(num_samples=SMALL, seed=0, data_root=task.data_root).full_dataset(progress=False)
    assert minari_io.transitions_digest(again) == minari_io.transitions_digest(t)
    from_h5 = minari_io.read_minari(task.dataset_id, task.data_root)  # the Minari file, not the flat cache
    np.testing.assert_array_equal(from_h5.sim_states, t.sim_states)
    # The same seed drives the same episodes: a shorter dataset is the longer one's head.
    head, _ = gen.generate_roundabout(300, seed=0)
    for field in ("observations", "actions", "rewards", "sim_states", "terminals"):
        np.testing.assert_array_equal(getattr(head, field), getattr(t, field)[:300], err_msg=field)
    other, _ = gen.generate_roundabout(50, seed=1)
    assert not np.array_equal(other.observations, t.observations[:50])


def test_minari_rebuilds_the_env_from_the_dataset(stored, monkeypatch):
    import minari

    task, t = stored
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(task.data_root))
    ds = minari.load_dataset(task.dataset_id)
    assert ds.total_steps == SMALL
    env = ds.recover_environment()
    obs, _ = env.reset(seed=0)
    assert obs.shape == t.observations.shape[1:] and env.unwrapped.start_noise


def test_a_west_exit_or_crashes_stop_the_generation(monkeypatch):
    class WestExpert(RouteExpert):
        def __init__(self, env, exit):
            super().__init__(env, "west")

    monkeypatch.setattr(gen, "RouteExpert", WestExpert)
    with pytest.raises(gen.ExpertDataError, match="episode 0 .*north exit.* left by the west exit"):
        gen.generate_roundabout(10, seed=0)
    monkeypatch.undo()
    monkeypatch.setattr(gen, "outcome", lambda info: "crashed")
    with pytest.raises(gen.ExpertDataError, match=r"crashed in 1 of 1 episodes \(100.00%\).*fewer than 1%"):
        gen.generate_roundabout(10, seed=0)


def test_unknown_or_forbidden_exits_are_refused():
    with pytest.raises(ValueError, match=r"exits \['north', 'up'\] must be a non-empty list of east, north"):
        gen.generate_roundabout(10, seed=0, exits=("north", "up"))
    with pytest.raises(ValueError, match="include the west exit, which the offline data must never take"):
        gen.generate_roundabout(10, seed=0, exits=("east", "west"))
    with pytest.raises(ValueError, match="Expect `num_samples` to be positive"):
        RoundaboutTask(num_samples=0)


def test_the_task_is_registered_and_gym_make_builds_its_env():
    task = get_task("roundabout")
    assert (task.name, task.family, task.horizon, task.obs_dim, task.act_dim, task.sim_dim) == (
        "roundabout", "roundabout", 125, 42, 2, STATE_DIM)
    assert task.num_samples == 500_000 and task.dataset_id == "activerl/roundabout-v0"
    assert get_task("roundabout", num_samples=1000, seed=2).dataset_id == "activerl/roundabout-n1000-s2-v0"
    spec = gym.spec(gym_id("roundabout"))
    assert {k: v for k, v in spec.kwargs.items() if k != "minari_dataset_id"} == ENV_KWARGS
    env, own = gym.make(gym_id("roundabout")), task.make_env()
    np.testing.assert_array_equal(env.reset(seed=5)[0], own.reset(seed=5)[0])
    assert isinstance(env.unwrapped, RoundaboutDrivingEnv)
    assert env.unwrapped.minari_dataset_id == task.dataset_id


def test_rho_hat_is_the_eight_ring_points_in_traffic():
    task = get_task("roundabout")
    pool = task.candidate_pool()
    assert len(pool) == 64 and pool.sim_states.shape == (64, STATE_DIM)
    xy = pool.observations[:, :2].astype(np.float64)
    np.testing.assert_allclose(np.linalg.norm(xy, axis=1), RING_RADII[1], atol=1e-4)
    angles = np.degrees(np.arctan2(xy[::8, 1], xy[::8, 0]))
    np.testing.assert_allclose((90.0 - angles - 45.0 * np.arange(8) + 180.0) % 360.0, 180.0, atol=1e-3)
    assert np.all(pool.observations[:, 6] == 8.0)  # the expert's cruising speed
    assert pool.sim_states[:, 2].min() >= 2  # other cars about (some removed near the ego)
    # A candidate restarts exactly, with the full horizon ahead.
    sims, obs = task.candidate_states(np.random.default_rng(0), 3)
    env = task.make_env()
    for s, o in zip(sims, obs, strict=True):
        np.testing.assert_array_equal(env.reset_to(s)[0], o)
        assert env.steps == 0


def test_scores_are_0_for_random_and_100_for_the_west_expert():
    task = get_task("roundabout")
    ref = task.reference_returns
    assert (ref.random, ref.expert) == (0.0, 5.0) and "--families roundabout" in ref.source
    np.testing.assert_allclose(normalized_score(task, [0.0, 1.0, 5.0]), [0.0, 20.0, 100.0])


def test_data_make_roundabout_writes_the_dataset(tmp_path, monkeypatch, capsys):
    import activerl.tasks.roundabout as roundabout
    from activerl.cli import main

    monkeypatch.setenv("ACTIVERL_DATA_DIR", str(tmp_path))
    asked = []

    def in_this_process(*args, workers, **kwargs):  # the 2 processes are tested in test_roundabout_shards
        asked.append((workers, kwargs["work_dir"]))
        return gen.generate_roundabout(*args, workers=1, **kwargs)

    monkeypatch.setattr(roundabout, "generate_roundabout", in_this_process)
    assert main(["data", "make", "roundabout", "--num-samples", "120", "--seed", "1", "--workers", "2"]) == 0
    assert "activerl/roundabout-n120-s1-v0: 120 transitions" in capsys.readouterr().out
    assert minari_io.dataset_exists("activerl/roundabout-n120-s1-v0", tmp_path / "minari")
    assert asked == [(2, tmp_path / "minari" / ".work" / "roundabout-shards-1-120")]
    assert not asked[0][1].exists()  # removed once the dataset is stored
    assert main(["data", "make", "maze2d-medium", "--workers", "2"]) == 2
    assert "maze2d-medium's generator (maze2d) runs in one process" in capsys.readouterr().err
    assert main(["data", "make", "roundabout", "--workers", "0"]) == 2
    assert "Expect `--workers` to be at least 1, actually: 0" in capsys.readouterr().err


def test_outcomes_read_the_exits_off_the_returns():
    shares = RoundaboutTask.outcomes([1.0, 1.0, 5.0, 0.0])
    assert shares == {"east": 0.5, "west": 0.25, "other": 0.25}
    with pytest.raises(ValueError, match="2.5 is no exit's reward"):
        RoundaboutTask.outcomes([1.0, 2.5])
    with pytest.raises(ValueError, match="at least one"):
        RoundaboutTask.outcomes([])
