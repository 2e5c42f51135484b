"""The go1 tasks: the three names and their shared dataset, the flat-ground trot data (seeded,
resumable, reproducible from its stored states), rho-hat's states placed over the terrain's
cells with their heights recomputed, and what a wrong dataset or terrain stops with."""

from __future__ import annotations

import functools

import gymnasium as gym
import numpy as np
import pytest

from activerl.datasets import minari_io
from activerl.tasks import get_task, gym_id, normalized_score, task_names
from activerl.tasks import go1 as go1_task
from activerl.tasks import go1_generator as gen
from activerl.tasks.go1_env import OBS_DIM, PROPRIO_DIM, SIM_DIM, STATE_SLICES, Go1TerrainEnv
from activerl.tasks.go1_terrain import GRID, LAYOUTS

ROWS, HORIZON = 150, 30  # 5 short episodes


def cells_of(task, kind):
    kinds = task.placer.terrain.kinds
    return [i * GRID + j for i in range(GRID) for j in range(GRID) if kinds[i, j] == kind]


def digest(t):
    return [getattr(t, f).tobytes() for f in ("observations", "actions", "rewards", "next_observations",
                                              "terminals", "timeouts", "episode_ids", "sim_states")]


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """go1-medium on 150 rows of 30-step trot episodes, stored under a temporary data root."""
    root = tmp_path_factory.mktemp("go1-data")
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(go1_task, "generate_go1", functools.partial(gen.generate_go1, horizon=HORIZON))
        task = go1_task.Go1Task("go1-medium", num_samples=ROWS, seed=2, data_root=root)
        task.full_dataset(progress=False)
        yield task


def test_the_three_terrains_are_tasks_sharing_one_dataset():
    names = [n for n in task_names() if n.startswith("go1-")]
    assert names == ["go1-easy", "go1-medium", "go1-hard"] == list(LAYOUTS)
    for name in names:
        task = get_task(name)
        assert (task.family, task.horizon, task.obs_dim, task.act_dim) == ("go1", 1000, 235, 12)
        assert task.sim_dim == SIM_DIM == 75
        assert task.parallel_generation and task.make_env().terrain_name == name
        assert task.dataset_id == task.full_dataset_id == "activerl/go1-flat-v0"
        assert gym.spec(gym_id(name)).kwargs == {"terrain": name, "minari_dataset_id": "activerl/go1-flat-v0"}
        assert task.positions(np.zeros((3, OBS_DIM))) is None  # no world position in the observation
    assert get_task("go1-hard", num_samples=1000, seed=3).dataset_id == "activerl/go1-flat-n1000-s3-v0"
    # go1-hard is evaluated on its terrain and explored on go1-medium's, as in the paper
    hard = get_task("go1-hard")
    assert hard.make_env().terrain_name == "go1-hard"
    assert hard.make_collection_env().terrain_name == hard.placer.terrain_name == "go1-medium"
    assert get_task("go1-medium").make_collection_env().terrain_name == "go1-medium"


def test_episodes_are_seeded_and_end_in_a_fall_or_a_timeout():
    env = Go1TerrainEnv("go1-easy", horizon=HORIZON)
    a = gen.run_episodes(env, 3, first=5, count=2, horizon=HORIZON)
    b = gen.run_episodes(Go1TerrainEnv("go1-easy", horizon=HORIZON), 3, first=5, count=2, horizon=HORIZON)
    for f in (*gen.ROW_FIELDS, "lengths"):
        np.testing.assert_array_equal(a[f], b[f])
    assert a["lengths"].tolist() == [HORIZON, HORIZON] and a["outcomes"].tolist() == ["walked", "walked"]
    ends = np.cumsum(a["lengths"]) - 1
    assert np.flatnonzero(a["timeouts"]).tolist() == ends.tolist() and not a["terminals"].any()
    inner = np.setdiff1d(np.arange(len(a["rewards"]) - 1), ends)
    np.testing.assert_array_equal(a["next_observations"][inner], a["observations"][inner + 1])
    # Episode 6 alone is the pair's second; another seed is another episode.
    c = gen.run_episodes(env, 3, first=6, count=1, horizon=HORIZON)
    np.testing.assert_array_equal(c["observations"], a["observations"][HORIZON:])
    d = gen.run_episodes(env, 4, first=6, count=1, horizon=HORIZON)
    assert not np.array_equal(d["actions"], c["actions"])


def test_a_fall_is_a_terminal_on_its_row(monkeypatch):
    env = Go1TerrainEnv("go1-easy", horizon=HORIZON)
    step = env.step
    calls = {"n": 0}

    def fall_on_fourth(action):
        calls["n"] += 1
        obs, r, term, trunc, info = step(action)
        return obs, r, term or calls["n"] == 4, trunc, info

    monkeypatch.setattr(env, "step", fall_on_fourth)
    out = gen.run_episodes(env, 0, 0, 1, horizon=HORIZON)
    assert out["lengths"].tolist() == [4] and out["outcomes"].tolist() == ["fell"]
    assert out["terminals"].tolist() == [False, False, False, True] and not out["timeouts"].any()


def test_shards_resume_to_the_same_dataset(tmp_path):
    kwargs = dict(num_samples=100, seed=1, episodes_per_shard=1, horizon=HORIZON)
    whole, summary = gen.generate_go1(**kwargs, work_dir=tmp_path / "a")
    assert len(whole) == 100 and whole.timeouts[-1] and whole.sim_states.shape == (100, SIM_DIM)
    assert summary == {"episodes": 4, "falls": 0, "fall_share": 0.0, "outcomes": {"walked": 4}}
    work = tmp_path / "b"
    gen.generate_go1(**kwargs, work_dir=work)
    for p in sorted(work.glob("shard-*.npz"))[1:]:  # killed after the first shard
        p.unlink()
    again, _ = gen.generate_go1(**kwargs, work_dir=work)
    assert digest(again) == digest(whole)
    other_shards, _ = gen.generate_go1(100, 1, work_dir=tmp_path / "c", episodes_per_shard=3, horizon=HORIZON)
    assert digest(other_shards) == digest(whole)
    with pytest.raises(ValueError, match="Expect `num_samples` to be positive, actually: 0"):
        gen.generate_go1(0, 1)


def test_data_make_go1_writes_the_shared_dataset(tmp_path, monkeypatch, capsys):
    from activerl.cli import main

    monkeypatch.setenv("ACTIVERL_DATA_DIR", str(tmp_path))
    asked = []

    def in_this_process(*args, workers, **kwargs):  # 2 processes: episode_shards' own tests
        asked.append((workers, kwargs["work_dir"]))
        return gen.generate_go1(*args, workers=1, horizon=HORIZON, **kwargs)

    monkeypatch.setattr(go1_task, "generate_go1", in_this_process)
    assert main(["data", "make", "go1-easy", "--num-samples", "60", "--seed", "1", "--workers", "2"]) == 0
    assert "activerl/go1-flat-n60-s1-v0: 60 transitions" in capsys.readouterr().out
    assert asked == [(2, tmp_path / "minari" / ".work" / "go1-flat-shards-1-60")]
    assert not asked[0][1].exists()  # removed once the dataset is stored
    assert main(["data", "make", "go1-hard", "--num-samples", "60", "--seed", "1"]) == 0  # stored: read
    assert len(asked) == 1


def test_a_stored_row_replays_exactly(tiny):
    t = tiny.full_dataset()
    assert len(t) == ROWS and minari_io.dataset_exists(tiny.dataset_id, tiny.data_root)
    assert tiny.dataset_id == "activerl/go1-flat-n150-s2-v0"
    stored = minari_io.read_minari(tiny.dataset_id, tiny.data_root)  # the Minari files, not the flat cache
    assert digest(stored)[:-1] == digest(t)[:-1]
    np.testing.assert_array_equal(stored.sim_states, t.sim_states)
    env = Go1TerrainEnv("go1-easy")  # the data's terrain
    for i in (0, 17, 95):
        obs, _ = env.reset_to(stored.sim_states[i])
        np.testing.assert_array_equal(obs, stored.observations[i])
        next_obs, reward, terminated, _, _ = env.step(stored.actions[i])
        np.testing.assert_array_equal(next_obs, stored.next_observations[i])
        assert np.float32(reward) == stored.rewards[i] and terminated == stored.terminals[i]
        if not (stored.terminals[i] or stored.timeouts[i]):
            np.testing.assert_array_equal(env.sim_state(), stored.sim_states[i + 1])
    # Another go1 task reads the same stored data.
    other = go1_task.Go1Task("go1-hard", num_samples=ROWS, seed=2, data_root=tiny.data_root)
    assert digest(other.offline_dataset(progress=False)) == digest(t)


def test_placed_candidates_see_the_terrain_where_they_are_placed(tiny):
    t = tiny.full_dataset()
    placer, flat_ground = tiny.placer, gen.DATA_TERRAIN
    row = t.sim_states[40]
    data_obs = t.observations[40]
    up, flat = cells_of(tiny, "up")[0], cells_of(tiny, "flat")[0]
    source = go1_task.task_terrain(flat_ground)
    on_stairs, on_flat = placer.place(np.stack([row, row]), [up, flat], [[2.0, 0.5], [0.0, 0.0]],
                                      source=source)
    seen_stairs, seen_flat = placer.observations(np.stack([on_stairs, on_flat]))
    # The same body state (proprioception), other ground: over the steps the heights differ.
    np.testing.assert_array_equal(seen_stairs[:PROPRIO_DIM], data_obs[:PROPRIO_DIM])
    assert np.abs(seen_stairs[PROPRIO_DIM:] - data_obs[PROPRIO_DIM:]).max() > 0.5
    np.testing.assert_array_equal(seen_flat, data_obs)  # a flat cell's centre looks like the data
    # Its height above the ground under it is kept (from the flat ground it was recorded on).
    ground = placer.terrain.highest_under(on_stairs[:2])
    assert on_stairs[2] - ground == pytest.approx(row[2])
    # rho-hat's draws: dataset body states, observed where they were placed.
    sims, obs = tiny.candidate_states(np.random.default_rng(0), 200)
    assert sims.shape == (200, SIM_DIM) and obs.shape == (200, OBS_DIM)
    np.testing.assert_array_equal(obs, placer.observations(sims))
    proprio = {r.tobytes() for r in t.observations[:, :PROPRIO_DIM]}
    assert all(o[:PROPRIO_DIM].tobytes() in proprio for o in obs)
    kinds = np.array([placer.terrain.cell_kind(xy) for xy in sims[:, :2]])
    relief = np.ptp(obs[:, PROPRIO_DIM:], axis=1)
    assert (relief[kinds != "flat"] > 0.2).mean() > 0.5 and (kinds != "flat").sum() > 20
    again = tiny.candidate_states(np.random.default_rng(0), 200)
    np.testing.assert_array_equal(again[0], sims)
    # Where a Go1 trajectory went is read off its simulator states (its observation has no x, y).
    np.testing.assert_array_equal(tiny.trajectory_positions(t), t.sim_states[:, :2])
    np.testing.assert_array_equal(tiny.start_record(t, np.array([0, 40])),
                                  t.sim_states[[0, 40], :2].astype(np.float32))
    # At rest: velocities zeroed and observed again.
    rest, rest_obs = tiny.at_rest(sims[:3], obs[:3])
    assert not rest[:, STATE_SLICES["qvel"]].any() and not rest_obs[:, 0:6].any()
    np.testing.assert_array_equal(rest_obs[:, PROPRIO_DIM:], obs[:3, PROPRIO_DIM:])


def test_bad_terrain_dataset_and_state_are_refused(tiny):
    with pytest.raises(ValueError, match="unknown Go1 terrain 'go1-extreme'; known: go1-easy"):
        go1_task.Go1Task("go1-extreme")
    with pytest.raises(ValueError, match="unknown task 'go1-extreme'"):
        get_task("go1-extreme")
    t = tiny.full_dataset()
    wrong = t.select(np.arange(len(t)))
    object.__setattr__(wrong, "observations", wrong.observations[:, :234])
    with pytest.raises(ValueError, match=r"go1-flat-n150-s2-v0.*\(234,\).*observes \(235,\).*--force"):
        tiny._checked(wrong, tiny.full_dataset_id)
    nan = t.select(np.arange(len(t)))
    object.__setattr__(nan, "sim_states", nan.sim_states.copy())
    nan.sim_states[7, 20] = np.nan
    with pytest.raises(ValueError, match=r"row 7 holds nan at index 20 \(qvel\)"):
        tiny._checked(nan, tiny.full_dataset_id)
    with pytest.raises(ValueError, match=r"finite, got nan at index 20 \(qvel\)"):
        tiny.make_env().reset_to(nan.sim_states[7])


def test_scores_are_0_for_random_actions_and_100_for_the_trot_on_flat_ground():
    task = get_task("go1-hard")
    ref = task.reference_returns
    assert ref.random < ref.expert and "--families go1" in ref.source
    assert ref == get_task("go1-easy").reference_returns  # one scale for the three terrains
    np.testing.assert_allclose(normalized_score(task, [ref.random, ref.expert]), [0.0, 100.0])


def test_the_family_preset_runs_bppo_in_rounds():
    """BC offline (100k updates < bc_steps), then BPPO in rounds of 1,000 steps with pi_old replaced
    and the clip's decay restarted at each (docs/findings.md#go1-bppo)."""
    from activerl.experiment.config import make_config

    cfg = make_config("go1-hard", "active")
    lc = cfg.learner_config
    assert cfg.learner == "bppo" and cfg.offline_steps <= lc.bc_steps
    assert (lc.k_steps, lc.restart_decay, lc.old_policy_update) == (1000, True, "always")
    assert (cfg.agent.exploration.epsilon, cfg.agent.exploration.noise_scale) == (0.3, 0.0)
    assert cfg.model_config.hidden == 512
