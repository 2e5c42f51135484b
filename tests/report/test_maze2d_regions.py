import json

import numpy as np
import pytest

from activerl.tasks.registry import get_task
from tests.benchmark_scripts import load_benchmark


@pytest.fixture(scope="module")
def regions():
    return load_benchmark("maze2d_regions")


def test_out_to_reward_needs_the_data_region_before_the_reward(regions):
    in_data = np.array([1, 0, 0, 0, 0, 0, 0, 1, 1], bool)
    rewards = np.array([0, 0, 1, 1, 0, 0, 1, 0, 0], np.float32)
    episodes = np.array([0, 0, 0, 1, 1, 1, 2, 2, 2])
    # 0: in the data's region, then rewarded; 1: rewarded, never in it; 2: rewarded, then in it
    assert regions.out_to_reward(in_data, rewards, episodes) == 1
    assert regions.out_to_reward(in_data, rewards, np.zeros(9, int)) == 1  # one trajectory
    assert regions.out_to_reward(in_data[:0], rewards[:0], episodes[:0]) == 0


def test_effective_cells_counts_equally_visited_cells(regions):
    a, b = [1, 1], [2, 5]
    assert regions.effective_cells(np.array([a, a, b, b])) == pytest.approx(2.0)
    assert regions.effective_cells(np.array([a, a, a])) == pytest.approx(1.0)
    assert 1.0 < regions.effective_cells(np.array([a, a, a, b])) < 2.0  # uneven: fewer than 2
    assert regions.effective_cells(np.zeros((0, 2))) is None


def test_region_summary_splits_the_evaluation_by_where_episodes_started(regions, tmp_path):
    task = get_task("maze2d-large-hard")
    run = tmp_path / "maze2d-large-hard" / "td3bc-active" / "seed3"
    (run / "collected").mkdir(parents=True)
    (run / "config.json").write_text(json.dumps({"task": "maze2d-large-hard", "seed": 3}))
    lines = [{"epoch": 0, "score_mean": 0.0, "scores": [0.0] * 20}]
    for epoch in (1, 2, 3):
        pruned = task.inside_region(regions.evaluation_starts(task, 3, epoch, 20).astype(np.float32))
        assert 0 < pruned.sum() < 20  # 20 resets over the whole maze land on both sides
        scores = np.where(pruned, 10.0 * epoch, -1.0)  # epoch 1 is not read with last=2
        lines.append({"epoch": epoch, "score_mean": float(scores.mean()), "scores": scores.tolist()})
    (run / "metrics.jsonl").write_text("\n".join(json.dumps(line) for line in lines) + "\n")
    s = regions.region_summary(run, last=2)
    assert s["epochs"] == 2 and s["eval_data_region"] == -1.0 and s["eval_pruned_region"] > 20.0
    assert s["collected_steps"] == 0 and s["final"] == lines[-1]["score_mean"]
    # collected data: one trajectory leaves the data's region and is rewarded in the pruned one
    data_xy = next(xy for xy in (task.layout.cell_to_xy(np.array(c)) for c in task.layout.free_cells)
                   if not task.inside_region(np.array([*xy, 0.0, 0.0], np.float32)))
    goal_xy = task.layout.cell_to_xy(np.array(task.layout.goal_cell))
    obs = np.array([[*data_xy, 0, 0], [*goal_xy, 0, 0], [*goal_xy, 0, 0]], np.float32)
    np.savez(run / "collected" / "epoch_001.npz", observations=obs, next_observations=obs[[1, 2, 2]],
             rewards=np.array([0, 1, 1], np.float32), episode_ids=np.array([0, 0, 1]))
    s = regions.region_summary(run, last=2)
    assert (s["collected_steps"], s["crossings_out"], s["out_to_reward"]) == (3, 1, 1)
    assert s["data_region_share"] == pytest.approx(1 / 3)
    # the two pruned-region steps sit in the goal's cell, at rest; the large maze's pruned region
    # (D4RL column > 3.4) reaches the free cells of columns 4-10 and the edge of column 3's (2.5-3.5)
    assert s["pruned_cells_effective"] == pytest.approx(1.0) and s["slow_share"] == 1.0
    assert s["pruned_cells_free"] == sum(c[1] >= 3 for c in task.layout.free_cells)
    with pytest.raises(ValueError, match="last"):
        regions.region_summary(run, last=0)


def test_pruned_free_cells_counts_the_cells_a_region_edge_cuts(regions):
    # large-easy: D4RL x > 5.2 and y > 7 reaches rows 5-8 (row 5 spans 4.5-5.5) and columns 7-10
    # (column 7's centre, y = 7, is outside, half its square inside); medium-easy: x > 4 and
    # y > 4.5 reaches rows 4+ and columns 5+ (column 4 ends at 4.5, where the region begins)
    for name, row, col in (("maze2d-large-easy", 5, 7), ("maze2d-medium-easy", 4, 5)):
        cells = get_task(name).layout.free_cells
        assert regions.pruned_free_cells(get_task(name)) == sum(i >= row and j >= col for i, j in cells)


def test_region_summary_names_a_task_without_a_pruned_region(regions, tmp_path):
    (tmp_path / "config.json").write_text(json.dumps({"task": "maze2d-large", "seed": 0}))
    with pytest.raises(ValueError, match="maze2d-large"):
        regions.region_summary(tmp_path)
