"""The dataset-evolution figure: one row per shown epoch; the uncertainty map's column only where
the run kept a grid (maze2d) and not for antmaze, whose uncertainty is no function of (x, y)."""

from __future__ import annotations

import matplotlib.image
import numpy as np
import pytest

from activerl.experiment.run_dir import Positions
from activerl.report.trajectories import dataset_evolution_figure
from activerl.tasks import get_task


def _epoch(rng, lo, hi, steps: int) -> Positions:
    xy = rng.uniform(lo, hi, size=(steps, 2)).astype(np.float32)
    starts = np.zeros(steps, bool)
    starts[::10] = True
    return Positions(xy, starts, steps)


def test_the_map_column_is_drawn_only_where_a_grid_was_kept(tmp_path):
    task = get_task("antmaze-umaze-30")
    rng = np.random.default_rng(0)
    epochs = [_epoch(rng, 0.0, 8.0, 40) for _ in range(3)]
    offline = rng.uniform(0.0, 8.0, size=(100, 2))
    sizes = {}
    for with_grid in (False, True):
        grids = [(np.ones((24, 24), np.float32), 8) if with_grid else None for _ in range(4)]
        path = tmp_path / f"evolution-{with_grid}.png"
        dataset_evolution_figure(task, offline, epochs, grids, [1, 3], path, "t")
        sizes[with_grid] = matplotlib.image.imread(path).shape[:2]
    assert sizes[True][0] == pytest.approx(sizes[False][0], rel=0.02)  # two rows either way
    assert sizes[True][1] / sizes[False][1] == pytest.approx(4 / 3, rel=0.05)  # a fourth column
    with pytest.raises(ValueError, match="no epoch of"):
        dataset_evolution_figure(task, offline, epochs, [None], [9], tmp_path / "x.png", "t")
