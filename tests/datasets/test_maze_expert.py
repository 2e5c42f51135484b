"""The waypoint expert: shortest paths on the grid, and it reaches the goal from every cell."""

from __future__ import annotations

from collections import deque

import numpy as np
import pytest

from activerl.tasks.maze2d import HORIZONS, Maze2dEnv
from activerl.tasks.maze_expert import MazeExpert, plan_cells
from activerl.tasks.maze_layouts import LAYOUTS


def _bfs_distance(layout, start, goal):
    walls = layout.walls
    seen, queue = {start: 0}, deque([start])
    while queue:
        c = queue.popleft()
        for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            n = (c[0] + di, c[1] + dj)
            if not walls[n] and n not in seen:
                seen[n] = seen[c] + 1
                queue.append(n)
    return seen[goal]


@pytest.mark.parametrize("maze", ["umaze", "medium", "large"])
def test_plan_is_a_shortest_path(maze):
    layout = LAYOUTS[maze]
    goal = layout.goal_cell
    for start in layout.free_cells:
        path = plan_cells(layout, start, goal)
        assert path[-1] == goal
        expected = max(_bfs_distance(layout, start, goal), 1)  # start == goal: the goal itself
        assert len(path) == expected
        for a, b in zip([start, *path[:-1]], path, strict=True):  # unit moves through free cells
            assert abs(a[0] - b[0]) + abs(a[1] - b[1]) <= 1 and not layout.walls[b]


@pytest.mark.parametrize("maze", ["umaze", "medium", "large"])
def test_expert_reaches_the_goal_from_every_cell(maze):
    env = Maze2dEnv(maze)
    layout = env.layout
    expert = MazeExpert(layout, rng=np.random.default_rng(0))
    for cell in layout.free_cells:
        obs, _ = env.reset_to(np.concatenate([layout.cell_to_xy(cell), [0.0, 0.0]]))
        expert.reset()
        for _ in range(HORIZONS[maze]):
            obs, reward, _, _, _ = env.step(expert.act(obs))
            if reward > 0:
                break
        assert reward == 1.0, f"{maze}: the expert did not reach the goal from cell {cell}"
        # and it stays: the goal is held for the rest of the episode
        for _ in range(50):
            obs, reward, _, _, _ = env.step(expert.act(obs))
            assert reward == 1.0, f"{maze}: the expert left the goal after arriving from {cell}"


def test_plan_rejects_a_wall_cell():
    with pytest.raises(ValueError, match="start_cell"):
        plan_cells(LAYOUTS["umaze"], (0, 0), (1, 1))
    with pytest.raises(ValueError, match="shape"):
        MazeExpert(LAYOUTS["umaze"]).act(np.zeros(3))
