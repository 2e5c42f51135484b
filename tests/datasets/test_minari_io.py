"""Minari round trip, Minari-client compatibility, atomic writes and bad files."""

from __future__ import annotations

import os
import threading
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from activerl.datasets import minari_io
from activerl.datasets.cache import data_dir, minari_root
from activerl.datasets.minari_io import read_minari, transitions_digest, write_minari
from activerl.datasets.transforms import prune_region
from activerl.datasets.transitions import Transitions
from activerl.tasks import get_task
from activerl.tasks.dataset_store import load_or_generate
from activerl.tasks.maze2d import Maze2dEnv, Maze2dTask

DATASET_ID = "activerl/test-medium-v0"


def _write(t, root, dataset_id=DATASET_ID, **kw):
    env = Maze2dEnv("medium")
    return write_minari(t, dataset_id, root, observation_space=env.observation_space,
                        action_space=env.action_space, nq=2, env_spec=env.env_spec(), **kw)


@pytest.fixture(scope="module")
def small(medium_stream):
    return medium_stream.select(np.arange(3000))  # 5 episodes of 600


@pytest.fixture()
def written(small, tmp_path):
    _write(small, tmp_path)
    return tmp_path


def test_round_trip_is_exact(small, written):
    back = read_minari(DATASET_ID, written)
    assert transitions_digest(back) == transitions_digest(small)
    assert back.source.endswith("main_data.hdf5")


def test_a_minari_client_reads_it(small, written, monkeypatch):
    import minari

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(written))
    ds = minari.load_dataset(DATASET_ID)
    assert ds.total_steps == len(small) and ds.total_episodes == 5
    ep = next(ds.iterate_episodes())
    np.testing.assert_array_equal(ep.observations[:-1], small.observations[:600])
    np.testing.assert_array_equal(ep.observations[1:], small.next_observations[:600])
    np.testing.assert_array_equal(ep.truncations, small.timeouts[:600])
    np.testing.assert_array_equal(ep.infos["qpos"][:-1], small.sim_states[:600, :2])
    env = ds.recover_environment()
    assert env.reset(seed=0)[0].shape == (4,)


def test_interrupted_write_leaves_nothing(small, tmp_path, monkeypatch):
    def boom(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(minari_io, "atomic_write_json", boom)  # after Minari wrote its files
    with pytest.raises(KeyboardInterrupt):
        _write(small, tmp_path)
    assert not minari_io.dataset_path(DATASET_ID, tmp_path).exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".tmp")]


def test_overwrite_is_explicit(small, written):
    with pytest.raises(FileExistsError, match="already exists"):
        _write(small, written)
    _write(small.select(np.arange(1200)), written, overwrite=True)
    assert len(read_minari(DATASET_ID, written)) == 1200


def test_missing_dataset_names_the_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="activerl.json"):
        read_minari("activerl/nothing-v0", tmp_path)


def test_corrupt_file_names_the_file(written):
    h5 = minari_io.dataset_path(DATASET_ID, written) / "data" / "main_data.hdf5"
    h5.write_bytes(h5.read_bytes()[:5000])
    with pytest.raises(ValueError, match="main_data.hdf5"):
        read_minari(DATASET_ID, written)


def test_changed_array_fails_the_digest(written):
    h5 = minari_io.dataset_path(DATASET_ID, written) / "data" / "main_data.hdf5"
    with h5py.File(h5, "a") as f:
        f["episode_2/actions"][5] = [0.5, 0.5]
    with pytest.raises(ValueError, match="sha256"):
        read_minari(DATASET_ID, written)


def test_missing_field_and_wrong_length_are_named(written):
    # The file checksum catches any edit first; verify=False shows what the structural checks say.
    h5 = minari_io.dataset_path(DATASET_ID, written) / "data" / "main_data.hdf5"
    with h5py.File(h5, "a") as f:
        del f["episode_1/infos/qpos"]
        rewards = f["episode_3/rewards"][:]
        del f["episode_3/rewards"]
        f["episode_3/rewards"] = rewards[:-1]
    with pytest.raises(minari_io.DataFileError, match=r"main_data.hdf5: `episode_1`.*infos/qpos.*missing"):
        read_minari(DATASET_ID, written, verify=False)
    with h5py.File(h5, "a") as f:
        f["episode_1/infos/qpos"] = np.zeros((601, 2))
    with pytest.raises(minari_io.DataFileError, match=r"episode_3.*`rewards` has 599 rows"):
        read_minari(DATASET_ID, written, verify=False)
    with pytest.raises(minari_io.DataFileError, match=r"main_data.hdf5: has \d+ bytes where activerl.json"):
        read_minari(DATASET_ID, written)


def test_inconsistent_arrays_are_rejected(small, tmp_path):
    with pytest.raises(ValueError, match="`rewards` has 10 rows"):
        Transitions(**{**{f: getattr(small, f) for f in ("observations", "actions", "next_observations",
                                                          "terminals", "timeouts", "episode_ids")},
                       "rewards": small.rewards[:10]})
    broken = Transitions(**{**small.__dict__, "next_observations": small.observations.copy()})
    with pytest.raises(ValueError, match="not a chain"):
        _write(broken, tmp_path)
    open_end = Transitions(**{**small.__dict__, "timeouts": np.zeros(len(small), bool)})
    with pytest.raises(ValueError, match="does not end"):
        _write(open_end, tmp_path)
    assert not minari_io.dataset_path(DATASET_ID, tmp_path).exists()


def test_cache_dir_from_environment(monkeypatch, tmp_path):
    monkeypatch.setenv("ACTIVERL_DATA_DIR", str(tmp_path / "cache"))
    assert data_dir() == tmp_path / "cache" and minari_root() == tmp_path / "cache" / "minari"
    monkeypatch.delenv("ACTIVERL_DATA_DIR")
    assert data_dir() == Path(os.path.expanduser("~/.cache/activerl"))
    monkeypatch.setenv("ACTIVERL_DATA_DIR", " ")
    with pytest.raises(ValueError, match="ACTIVERL_DATA_DIR"):
        data_dir()


def test_task_datasets_are_cached_and_derived(tmp_path, monkeypatch):
    monkeypatch.setenv("ACTIVERL_DATA_DIR", str(tmp_path))
    task = get_task("maze2d-medium-easy", num_samples=6000, seed=2)
    pruned = task.offline_dataset(progress=False)
    full = task.candidate_pool()
    assert len(full) == 6000 and 0 < len(pruned) < len(full)
    assert not task.inside_region(pruned.observations).any()
    assert transitions_digest(pruned) == transitions_digest(prune_region(full, task.inside_region))
    root = tmp_path / "minari"
    for dataset_id in ("activerl/maze2d-medium-n6000-s2-v0", "activerl/maze2d-medium-easy-n6000-s2-v0"):
        assert minari_io.dataset_exists(dataset_id, root)
    again = get_task("maze2d-medium-easy", num_samples=6000, seed=2)  # a fresh process would load
    assert transitions_digest(again.offline_dataset()) == transitions_digest(pruned)
    assert transitions_digest(again.candidate_pool()) == transitions_digest(full)
    sims, obs = again.candidate_states(np.random.default_rng(0), 8)
    assert sims.shape == (8, 4) and obs.shape == (8, 4)


def test_stale_cache_is_reported(tmp_path):
    task = Maze2dTask("umaze", num_samples=1000, seed=0, data_root=tmp_path)
    t = task.full_dataset(progress=False)
    meta = {**minari_io.read_sidecar(task.full_dataset_id, tmp_path)["metadata"], "generator_version": -1}
    _write(t, tmp_path, dataset_id=task.full_dataset_id, overwrite=True, metadata=meta)
    with pytest.raises(ValueError, match="generator_version"):
        Maze2dTask("umaze", num_samples=1000, seed=0, data_root=tmp_path).full_dataset()


def test_two_processes_needing_one_dataset_generate_it_once(small, tmp_path):
    # Two sweeps on tasks of one maze both need its full dataset: one generates, the other waits
    # on the lock and reads what was written (each thread opens the lock file itself, as a second
    # process would).
    calls, results = [], []

    def generate():
        calls.append(1)
        time.sleep(0.3)  # long enough for the other thread to reach the lock
        return small

    def write(t, dataset_id, metadata):
        _write(t, tmp_path, dataset_id=dataset_id, metadata=metadata)

    def need():
        results.append(load_or_generate(DATASET_ID, tmp_path, {"kind": "test"}, "test", generate, write))

    threads = [threading.Thread(target=need) for _ in range(2)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    assert len(calls) == 1 and len(results) == 2
    assert {transitions_digest(t) for t in results} == {transitions_digest(small)}
