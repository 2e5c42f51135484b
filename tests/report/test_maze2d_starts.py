import json

import numpy as np
import pytest

from activerl.experiment.run_dir import RunDir
from activerl.tasks.registry import get_task
from tests.benchmark_scripts import load_benchmark


@pytest.fixture(scope="module")
def starts():
    return load_benchmark("maze2d_starts")


def test_goal_distance_counts_moves_along_the_corridors(starts):
    layout = get_task("maze2d-large-hard").layout
    goal = np.array(layout.goal_cell)
    free = set(layout.free_cells)
    neighbour = next(tuple(goal + d) for d in ((0, 1), (0, -1), (1, 0), (-1, 0)) if tuple(goal + d) in free)
    xy = layout.cell_to_xy(np.array([goal, neighbour]))
    assert list(starts.goal_distance_cells(layout, xy)) == [0, 1]
    # the farthest free cell is farther along the corridors than in a straight line
    far = max(free, key=lambda c: abs(c[0] - goal[0]) + abs(c[1] - goal[1]))
    assert starts.goal_distance_cells(layout, layout.cell_to_xy(np.array([far])))[0] >= \
        abs(far[0] - goal[0]) + abs(far[1] - goal[1])


def _trajectory(obs, ret):
    return {"start_observation": list(obs), "episode_return": ret, "length": 10}


def _record(run, trajectories):
    """Epoch 1 of a run's summary: the trajectories' columns, and their starts as its positions."""
    starts = np.array([t["start_observation"] for t in trajectories], np.float32)
    RunDir(run).record_trajectories(1, trajectories)
    RunDir(run).record_positions(1, starts[:, :2], np.ones(len(starts), bool), starts)


def test_start_summary_bins_starts_and_their_reward(starts, tmp_path):
    task = get_task("maze2d-large-hard")
    layout = task.layout
    at_goal = [*layout.cell_to_xy(np.array(layout.goal_cell)), 3.0, 4.0]  # speed 5
    far_cell = max(layout.free_cells, key=lambda c: len(starts.plan_cells(layout, c, layout.goal_cell))
                   if c != layout.goal_cell else 0)
    far = [*layout.cell_to_xy(np.array(far_cell)), 0.0, 0.0]
    run = tmp_path / "maze2d-large-hard" / "td3bc-active" / "seed3"
    run.mkdir(parents=True)
    (run / "config.json").write_text(json.dumps({"task": "maze2d-large-hard", "seed": 3}))
    _record(run, [_trajectory(at_goal, 7.0), _trajectory(far, 0.0), _trajectory(far, 0.0)])
    s = starts.start_summary(run)
    assert s["trajectories"] == 3 and s["rewarded"] == 1 and s["reward"] == 7.0
    assert s["bins"][0]["starts"] == 1 and s["bins"][0]["reward"] == 7.0
    assert s["bins"][-1]["starts"] == 2 and s["bins"][-1]["reward"] == 0.0
    assert s["median_start_speed"] == 0.0 and s["seed"] == 3
    assert (s["pruned_reward"], s["known_reward"]) == (7.0, 0.0)  # the goal lies in the pruned region
    assert s["travel"] is None  # no trajectory travelled


def test_start_summary_reads_where_restricted_runs_travelled(starts, tmp_path):
    task = get_task("maze2d-large-hard")
    layout = task.layout
    goal = [*layout.cell_to_xy(np.array(layout.goal_cell)), 0.0, 0.0]
    cells = [[*layout.cell_to_xy(np.array(c)), 0.0, 0.0] for c in layout.free_cells]
    known = next(o for o in cells if not task.inside_region(np.array(o, np.float32)))
    run = tmp_path / "maze2d-large-hard" / "td3bc-restricted" / "seed0"
    run.mkdir(parents=True)
    (run / "config.json").write_text(json.dumps({"task": "maze2d-large-hard", "seed": 0}))
    trajectories = [
        {**_trajectory(goal, 5.0), "length": 300, "stop_reason": "horizon",
         "travel_target": known, "travel_reached": True, "travel_steps": 30},
        {**_trajectory(goal, 2.0), "length": 800, "stop_reason": "horizon",
         "travel_target": goal, "travel_reached": False, "travel_steps": 200},
        # travel_only_from_known: a reset that was unknown, explored from where it was
        {**_trajectory(goal, 7.0), "length": 800, "stop_reason": "horizon",
         "travel_target": None, "travel_reached": None, "travel_steps": 0}]
    _record(run, trajectories)
    t = starts.start_summary(run)["travel"]
    assert (t["trajectories"], t["pruned_share"], t["reached_share"]) == (2, 0.5, 0.5)
    assert t["reached_reward"] == 5.0
    assert t["median_travel_steps"] == 115.0
    assert t["median_goal_cells"] == np.median(starts.goal_distance_cells(
        layout, np.array([known[:2], goal[:2]])))
    assert t["budget_share"] == 230 / 1100 and t["median_explore_steps"] == (270 + 600) / 2
    assert t["stop_reasons"] == {"horizon": 2}
    far = starts.corridor_cells(layout, np.array([goal[:2]]), np.array([known[:2]]))[0]
    assert far > 0  # from the goal (the reset) to a cell of the data's region
    (hit,) = [b for b in t["bins"] if b["cells"][0] <= far <= b["cells"][1]]
    assert hit["travels"] == 1 and hit["reached_share"] == 1.0 and hit["median_reached_steps"] == 30.0
    at_goal = t["bins"][0]  # the second travel: reset and target in the goal cell, not reached
    assert (at_goal["travels"], at_goal["reached_share"], at_goal["median_reached_steps"]) == (1, 0.0, None)
    assert sum(b["travels"] for b in t["bins"]) == 2
    assert (t["untravelled"], t["untravelled_reward"], t["untravelled_pruned_share"]) == (1, 7.0, 1.0)


def test_corridor_cells_are_symmetric_and_zero_within_a_cell(starts):
    layout = get_task("maze2d-large-hard").layout
    free = [layout.cell_to_xy(np.array(c)) for c in layout.free_cells]
    a, b = np.array(free[:5]), np.array(free[-5:])
    there, back = starts.corridor_cells(layout, a, b), starts.corridor_cells(layout, b, a)
    assert (there == back).all() and (there > 0).all()
    assert (starts.corridor_cells(layout, a, a) == 0).all()
    with pytest.raises(ValueError):  # rows must pair up
        starts.corridor_cells(layout, a, b[:3])


def test_start_summary_names_a_run_without_collection(starts, tmp_path):
    (tmp_path / "config.json").write_text(json.dumps({"task": "maze2d-large-hard", "seed": 0}))
    with pytest.raises(FileNotFoundError, match="summary.npz"):
        starts.start_summary(tmp_path)
