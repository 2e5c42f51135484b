"""The Go1 terrain figure: the height image lies where the terrain is (x along columns, y along
rows, the grid's corner at the origin), and the figure draws the terrains and the methods' paths."""

from __future__ import annotations

import numpy as np
import pytest

from activerl.experiment.run_dir import Positions
from activerl.report.terrain_plot import MARGIN, grid_heights, terrain_figure
from activerl.tasks.go1_terrain import CELL, GRID, HORIZONTAL, make_terrain


def test_the_height_image_is_the_terrain_in_world_coordinates():
    terrain = make_terrain("go1-medium")
    image, (x0, x1, y0, y1) = grid_heights(terrain)
    assert (x0, y0) == (-MARGIN, -MARGIN) and x1 == y1 == GRID * CELL + MARGIN
    assert image.shape == (round((y1 - y0) / HORIZONTAL) + 1, round((x1 - x0) / HORIZONTAL) + 1)
    rng = np.random.default_rng(0)
    for x, y in rng.uniform(0.5, GRID * CELL - 0.5, size=(50, 2)):
        row, col = int(round((y - y0) / HORIZONTAL)), int(round((x - x0) / HORIZONTAL))
        ix, iy = int(round((x + 25.0) / HORIZONTAL)), int(round((y + 25.0) / HORIZONTAL))
        assert image[row, col] == terrain.heights[ix, iy]
    # a raised cell is raised in the image at its centre: the up pyramids' platforms
    i, j = np.argwhere(terrain.kinds == "up")[0]
    centre = (i * CELL + CELL / 2, j * CELL + CELL / 2)
    assert image[int(round((centre[1] - y0) / HORIZONTAL)), int(round((centre[0] - x0) / HORIZONTAL))] > 1.0


def _epoch(rng, steps: int) -> Positions:
    xy = rng.uniform(0, GRID * CELL, size=(steps, 2)).astype(np.float32)
    starts = np.zeros(steps, bool)
    starts[::10] = True
    return Positions(xy, starts, steps)


def test_the_figure_draws_the_terrains_and_each_methods_paths(tmp_path):
    rng = np.random.default_rng(1)
    panels = [("finetune", [_epoch(rng, 40), _epoch(rng, 40)]), ("active", [_epoch(rng, 30)])]
    path = tmp_path / "terrain.png"
    terrain_figure("go1-medium", rng.uniform(20, 30, size=(500, 2)), panels, path, title="t")
    assert path.stat().st_size > 10_000
    bare = tmp_path / "bare.png"
    terrain_figure("go1-medium", None, [], bare, title="terrains only")
    assert bare.stat().st_size > 10_000


def test_an_unknown_terrain_is_refused(tmp_path):
    with pytest.raises(ValueError, match="unknown Go1 terrain 'go1-moon'"):
        terrain_figure("go1-moon", None, [], tmp_path / "x.png", title="t")
