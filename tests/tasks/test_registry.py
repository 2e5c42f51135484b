"""Task registry, pruning regions in PointMaze coordinates, reference returns and scores."""

from __future__ import annotations

import numpy as np
import pytest

from activerl.tasks import get_task, normalized_score, task_names
from activerl.tasks.maze_layouts import LAYOUTS, PRUNE_REGIONS


def test_names_and_unknown_task():
    names = task_names()
    assert len(names) == len(set(names))
    assert len([n for n in names if n.startswith("maze2d-")]) == 12
    for maze in ("umaze", "medium", "large"):
        assert f"maze2d-{maze}" in names
        for region in ("easy", "medium", "hard"):
            assert f"maze2d-{maze}-{region}" in names
    with pytest.raises(ValueError, match="unknown task 'maze2d-huge'.*maze2d-large-hard"):
        get_task("maze2d-huge")


def test_task_attributes():
    t = get_task("maze2d-large-hard")
    assert (t.horizon, t.num_samples, t.seed, t.obs_dim, t.act_dim, t.sim_dim) == (800, 4_000_000, 0, 4, 2, 4)
    assert t.region is PRUNE_REGIONS["large"]["hard"] and t.layout is LAYOUTS["large"]
    assert t.dataset_id == "activerl/maze2d-large-hard-v0"
    assert t.full_dataset_id == "activerl/maze2d-large-v0"
    small = get_task("maze2d-medium-easy", num_samples=1000, seed=3)
    assert small.dataset_id == "activerl/maze2d-medium-easy-n1000-s3-v0"
    assert get_task("maze2d-umaze").region is None
    assert (get_task("maze2d-umaze").horizon, get_task("maze2d-medium").horizon) == (300, 600)


@pytest.mark.parametrize("maze, goal", [("large", (7, 9)), ("medium", (6, 6)), ("umaze", (1, 1))])
def test_layouts_and_goals_match_gymnasium_robotics(maze, goal):
    from gymnasium_robotics.envs.maze.point_maze import PointMazeEnv

    layout = LAYOUTS[maze]
    assert layout.goal_cell == goal  # the D4RL G cell of the notes' table
    env = PointMazeEnv(maze_map=layout.maze_map(), continuing_task=True)
    for cell in np.ndindex(*layout.shape):
        np.testing.assert_allclose(layout.cell_to_xy(cell), env.maze.cell_rowcol_to_xy(np.array(cell)))
        # D4RL puts cell (i, j) at world (i, j)
        np.testing.assert_allclose(layout.d4rl_to_xy(np.array(cell, float)), layout.cell_to_xy(cell))
    np.testing.assert_allclose(get_task(f"maze2d-{maze}").goal_xy, layout.d4rl_to_xy(np.array(goal, float)))


# (maze, region, D4RL points inside, D4RL points outside), from the rules in the notes' table
REGION_CASES = [
    ("large", "easy", [(5.21, 7.01), (7, 9), (8, 11)], [(5.19, 9), (7, 6.99), (1, 1)]),
    ("large", "medium", [(1, 6.21), (7, 9)], [(7, 6.19), (1, 1)]),
    ("large", "hard", [(1, 3.41), (7, 9)], [(7, 3.39), (3, 1)]),
    ("medium", "easy", [(4.01, 4.51), (6, 6)], [(3.99, 6), (6, 4.49)]),
    ("medium", "medium", [(1, 4.01), (6, 6)], [(6, 3.99)]),
    ("medium", "hard", [(1, 2.01)], [(6, 1.99)]),
    ("umaze", "easy", [(1.49, 1.99), (1, 1)], [(1.51, 1), (1, 2.01)]),
    ("umaze", "medium", [(1.99, 3)], [(2.01, 3)]),
    ("umaze", "hard", [(2.49, 1), (3, 2.01)], [(2.51, 1.99), (3, 1)]),
]


@pytest.mark.parametrize("maze, region, inside, outside", REGION_CASES)
def test_region_conversion_d4rl_to_pointmaze(maze, region, inside, outside):
    layout = LAYOUTS[maze]
    r = PRUNE_REGIONS[maze][region]
    xy_in = layout.d4rl_to_xy(np.array(inside, float))
    xy_out = layout.d4rl_to_xy(np.array(outside, float))
    assert r.contains(layout, xy_in).all()
    assert not r.contains(layout, xy_out).any()
    np.testing.assert_allclose(layout.xy_to_d4rl(xy_in), inside)  # the map is inverted exactly
    task = get_task(f"maze2d-{maze}-{region}")
    obs = np.concatenate([xy_in, np.zeros_like(xy_in)], axis=1)
    assert task.inside_region(obs).all()


def test_pointmaze_form_of_a_region():
    # large "x > 5.2 and y > 7" (D4RL row, col) is Y < 9/2 - 0.5 - 5.2 = -1.2 and X > 7 - 6 + 0.5 = 1.5
    layout, r = LAYOUTS["large"], PRUNE_REGIONS["large"]["easy"]
    assert r.contains(layout, np.array([1.51, -1.21])) and not r.contains(layout, np.array([1.49, -1.21]))
    assert not r.contains(layout, np.array([1.51, -1.19]))


def test_reference_returns_and_normalized_score():
    for maze in ("umaze", "medium", "large"):
        t = get_task(f"maze2d-{maze}")
        ref = t.reference_returns
        assert ref.expert > ref.random + 50  # the expert reaches the goal, random mostly does not
        assert "reference_returns.py" in ref.source
        np.testing.assert_allclose(normalized_score(t, [ref.random, ref.expert]), [0.0, 100.0])
        d = t.d4rl_reference_returns
        np.testing.assert_allclose(normalized_score(t, [d.random, d.expert], reference="d4rl"), [0, 100])
    assert get_task("maze2d-medium").d4rl_reference_returns.expert == 277.39
    assert get_task("maze2d-large-hard").reference_returns == get_task("maze2d-large").reference_returns


def test_reference_file_records_the_measurement():
    import json
    from importlib.resources import files

    data = json.loads((files("activerl.tasks") / "reference_returns.json").read_text())
    assert data["command"].startswith("python benchmarks/reference_returns.py")
    for maze in ("umaze", "medium", "large"):
        for policy in ("random", "expert"):
            entry = data["mazes"][maze][policy]
            assert entry["episodes"] >= 100 and entry["std"] >= 0
