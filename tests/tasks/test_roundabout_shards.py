"""The roundabout's data made in shards: the same arrays in one go, in 2 processes, or stopped and
resumed; only the episodes the data keeps are checked."""

from __future__ import annotations

import json
import logging

import numpy as np
import pytest

from activerl.datasets import minari_io
from activerl.tasks import roundabout_generator as gen
from activerl.tasks.roundabout import ENV_KWARGS

SMALL = 200  # transitions: about 4 episodes
EPISODES = 2  # per shard in the runs compared with the one-episode shards


def digest(t) -> str:
    return minari_io.transitions_digest(t)


@pytest.fixture(scope="module")
def straight():
    """The data made in one go, in shards of one episode."""
    return gen.generate_roundabout(SMALL, seed=0, episodes_per_shard=1)


def test_a_stopped_generation_resumes_to_the_same_arrays(straight, tmp_path, monkeypatch, caplog):
    work = tmp_path / "shards"
    run_shard = gen.generate_shard

    def killed_after_the_first(index, *args, **kwargs):
        if index > 0:
            raise RuntimeError("killed")
        return run_shard(index, *args, **kwargs)

    monkeypatch.setattr(gen, "generate_shard", killed_after_the_first)
    with pytest.raises(RuntimeError, match="killed"):
        gen.generate_roundabout(SMALL, 0, work_dir=work, episodes_per_shard=EPISODES)
    assert sorted(p.name for p in work.iterdir()) == ["shard-000000.npz", gen.SHARD_SETTINGS]

    ran = []

    def counted(index, *args, **kwargs):
        ran.append(index)
        return run_shard(index, *args, **kwargs)

    monkeypatch.setattr(gen, "generate_shard", counted)
    gen.shard_path(work, 1).write_bytes(b"not a zip")  # a damaged shard is run again
    with caplog.at_level(logging.WARNING, logger=gen.__name__):
        t, summary = gen.generate_roundabout(SMALL, 0, work_dir=work, episodes_per_shard=EPISODES)
    assert ran[0] == 1  # shard 0 was read, not run
    assert any("shard-000001.npz cannot be read" in r.getMessage() for r in caplog.records)
    assert digest(t) == digest(straight[0]) and summary == straight[1]
    assert len(t) == SMALL and t.timeouts[-1]


def test_two_processes_make_the_same_arrays(straight, tmp_path):
    t, summary = gen.generate_roundabout(SMALL, 0, workers=2, work_dir=tmp_path, episodes_per_shard=EPISODES)
    assert digest(t) == digest(straight[0]) and summary == straight[1]
    assert (tmp_path / "shard-000000.npz").is_file()  # left for the caller, who stores the data first
    with pytest.raises(ValueError, match="Expect `workers` to be at least 1, actually: 0"):
        gen.generate_roundabout(SMALL, 0, workers=0)


def test_only_the_kept_episodes_are_checked(tmp_path, monkeypatch):
    run_episodes = gen.run_episodes

    def west_after_the_first(env, seeds, first, exits):
        out = run_episodes(env, seeds, first, exits)
        out["outcomes"][1:] = gen.FORBIDDEN_EXIT
        return out

    monkeypatch.setattr(gen, "run_episodes", west_after_the_first)
    # 10 rows end inside episode 0: episode 1, run in the same shard, is not data.
    t, summary = gen.generate_roundabout(10, 0, work_dir=tmp_path, episodes_per_shard=2)
    assert summary["episodes"] == 1 and not t.episode_ids.any()
    first_length = int(np.load(gen.shard_path(tmp_path, 0))["lengths"][0])
    with pytest.raises(gen.ExpertDataError, match="episode 1 .*east exit.* left by the west exit"):
        gen.generate_roundabout(first_length + 1, 0, work_dir=tmp_path, episodes_per_shard=2)


def test_shards_of_other_settings_are_removed(tmp_path, caplog):
    (tmp_path / gen.SHARD_SETTINGS).write_text(json.dumps({"generator_version": 0}))
    gen.shard_path(tmp_path, 0).write_bytes(b"another generator's shard")
    with caplog.at_level(logging.WARNING, logger=gen.__name__):
        t, _ = gen.generate_roundabout(5, 0, work_dir=tmp_path, episodes_per_shard=1)
    assert any("removing its 1 shards" in r.getMessage() for r in caplog.records)
    assert digest(t) == digest(gen.generate_roundabout(5, 0)[0])
    settings = json.loads((tmp_path / gen.SHARD_SETTINGS).read_text())
    assert settings["generator_version"] == gen.GENERATOR_VERSION and settings["seed"] == 0


def test_shard_sizes_and_the_env():
    assert gen.DEFAULT_ENV_KWARGS == ENV_KWARGS
    assert gen.shard_episodes(500_000, 125) == gen.SHARD_EPISODES
    assert gen.shard_episodes(120, 125) == 1 and gen.shard_episodes(900, 125) == 8
