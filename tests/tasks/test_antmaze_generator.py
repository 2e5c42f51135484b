"""The antmaze data generator: the breadth-first planner, the variants' starts and goals, the
relabelled rewards, flips cut from the data, and shards that resume to the same arrays."""

from __future__ import annotations

import numpy as np
import pytest

from activerl.tasks import antmaze_generator as gen
from activerl.tasks.ant_controller import AntWaypointController
from activerl.tasks.antmaze_env import GOAL_RADIUS, AntMazeEnv, antmaze, flipped
from tests.tasks.ant_helpers import tiny_walker_policy


def test_bfs_distances_follow_the_corridor_and_the_planner_takes_the_next_cell():
    maze = antmaze("umaze")
    dist = gen.bfs_distances(maze, maze.goal_cell)
    # start (1, 1) -> (1, 3) -> (3, 3) -> goal (3, 1): around the U's wall, 6 moves
    assert dist[maze.start_cell] == 6 and dist[maze.goal_cell] == 0 and dist[2, 1] == -1
    planner = gen.WaypointPlanner(maze, maze.goal_cell, maze.goal_xy, np.random.default_rng(0))
    assert planner.next_cell((1, 1)) == (1, 2) and planner.next_cell((2, 3)) == (3, 3)
    w = planner.waypoint(maze.cell_to_xy((1, 1)))
    assert np.all(np.abs(w - maze.cell_to_xy((1, 2))) <= gen.WAYPOINT_JITTER)
    np.testing.assert_array_equal(planner.waypoint(maze.cell_to_xy((1, 1)) + 0.3), w)  # jitter per cell
    np.testing.assert_array_equal(planner.waypoint(maze.goal_xy + 0.2), maze.goal_xy)  # in the goal cell
    with pytest.raises(ValueError, match="is a wall"):
        gen.bfs_distances(maze, (2, 1))


def test_variants_draw_their_starts_and_goals():
    rng = np.random.default_rng(0)
    medium = antmaze("medium")
    assert gen.episode_cells(antmaze("umaze"), "umaze", rng) == ((1, 1), (3, 1))
    free = set(map(tuple, medium.layout.free_cells))
    draws = [gen.episode_cells(medium, "diverse", rng) for _ in range(200)]
    assert all(s in free and g in free and s != g for s, g in draws)
    assert len({g for _, g in draws}) > len(gen.PLAY_PAIRS["medium"])  # goals all over the maze
    # umaze-diverse: D4RL's umaze map marks one goal cell, the evaluation goal's; starts anywhere else
    umaze = antmaze("umaze")
    draws = [gen.episode_cells(umaze, "diverse", rng) for _ in range(200)]
    assert {g for _, g in draws} == {umaze.goal_cell}
    assert {s for s, _ in draws} == set(map(tuple, umaze.layout.free_cells)) - {umaze.goal_cell}
    assert gen.generator_version("umaze", "diverse") > gen.generator_version("medium", "diverse")
    play = {gen.episode_cells(medium, "play", rng) for _ in range(200)}
    assert play == set(gen.PLAY_PAIRS["medium"])
    for maze, pairs in gen.PLAY_PAIRS.items():  # every hand-picked cell is free and reachable
        m = antmaze(maze)
        for s, g in pairs:
            assert gen.bfs_distances(m, g)[s] > 0
    with pytest.raises(ValueError, match="the umaze's"):
        gen.check_variant("medium", "umaze")
    with pytest.raises(ValueError, match="no `play`"):
        gen.check_variant("umaze", "play")
    with pytest.raises(ValueError, match="unknown antmaze data variant"):
        gen.check_variant("medium", "expert")
    with pytest.raises(ValueError, match="unknown antmaze"):
        gen.generate_antmaze("huge", "diverse", 10, 0, policy=tiny_walker_policy())


def test_episodes_are_seeded_relabelled_to_the_evaluation_goal_and_end_in_timeouts():
    env = AntMazeEnv("umaze")
    controller = AntWaypointController(tiny_walker_policy())
    a = gen.run_episodes(env, controller, "diverse", 3, first=5, count=2, horizon=25)
    b = gen.run_episodes(AntMazeEnv("umaze"), controller, "diverse", 3, first=5, count=2, horizon=25)
    for f in (*gen.ROW_FIELDS, "lengths"):
        np.testing.assert_array_equal(a[f], b[f])
    n = int(a["lengths"].sum())
    assert all(len(a[f]) == n for f in gen.ROW_FIELDS)
    hit = np.hypot(*(a["next_observations"][:, :2].astype(np.float64) - env.goal_xy).T) <= GOAL_RADIUS
    np.testing.assert_array_equal(a["rewards"], hit.astype(np.float32))
    np.testing.assert_array_equal(a["terminals"], hit)
    ends = np.cumsum(a["lengths"]) - 1
    np.testing.assert_array_equal(np.flatnonzero(a["timeouts"]), ends[a["lengths"] > 0])
    # A row's next observation is the next row's observation within an episode, and the simulator
    # state is the observation (AntMaze observes its whole state).
    inner = np.setdiff1d(np.arange(n - 1), ends)
    np.testing.assert_array_equal(a["next_observations"][inner], a["observations"][inner + 1])
    np.testing.assert_allclose(a["sim_states"], a["observations"], atol=1e-5)
    assert not flipped(a["observations"]).any() and not flipped(a["next_observations"]).any()
    # Episode 6 alone is the second episode of the pair.
    c = gen.run_episodes(AntMazeEnv("umaze"), controller, "diverse", 3, first=6, count=1, horizon=25)
    np.testing.assert_array_equal(c["observations"], a["observations"][a["lengths"][0]:])


def test_a_flip_ends_the_episode_before_the_flipped_step(monkeypatch):
    env = AntMazeEnv("umaze")
    step = env.step
    calls = {"n": 0}

    def flip_on_fourth(action):
        calls["n"] += 1
        obs, r, term, trunc, info = step(action)
        return obs, r, term, trunc, {**info, "flipped": calls["n"] == 4}

    monkeypatch.setattr(env, "step", flip_on_fourth)
    out = gen.run_episodes(env, AntWaypointController(tiny_walker_policy()), "umaze", 0, 0, 1, horizon=10)
    assert out["lengths"].tolist() == [3] and out["outcomes"].tolist() == ["flipped"]
    assert out["timeouts"].tolist() == [False, False, True] and not out["terminals"].any()


def test_shards_resume_to_the_same_dataset(tmp_path):
    policy = tiny_walker_policy()
    kwargs = dict(maze="umaze", variant="diverse", num_samples=50, seed=1, policy=policy,
                  episodes_per_shard=1, horizon=20)
    whole, summary = gen.generate_antmaze(**kwargs, work_dir=tmp_path / "a")
    assert len(whole) == 50 and whole.timeouts[-1] and summary["episodes"] >= 1
    assert 0.0 <= summary["reward_share"] <= 1.0
    assert set(summary["outcomes"]) <= {"reached", "missed", "flipped"}
    # Kill after the first shard: remove the rest, generate again.
    work = tmp_path / "b"
    gen.generate_antmaze(**kwargs, work_dir=work)
    for p in sorted(work.glob("shard-*.npz"))[1:]:
        p.unlink()
    again, _ = gen.generate_antmaze(**kwargs, work_dir=work)
    for f in ("observations", "actions", "rewards", "terminals", "timeouts", "sim_states", "episode_ids"):
        np.testing.assert_array_equal(getattr(whole, f), getattr(again, f))
