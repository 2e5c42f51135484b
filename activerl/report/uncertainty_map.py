"""Uncertainty maps for maze tasks: a model's state uncertainty over the maze at zero velocity,
with the dataset's positions drawn on it and the pruned region outlined (the paper's figures).

`uncertainty_map` draws and saves one; the grid itself is computed by
`activerl.uncertainty.grid.uncertainty_grid` (the experiment loop saves one per epoch with it).
"""

from __future__ import annotations

import os
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.colors import LogNorm, Normalize

from activerl.datasets.transitions import Transitions
from activerl.report.maze_plot import draw_goal, draw_maze, draw_positions, draw_region, save_figure
from activerl.uncertainty.grid import uncertainty_grid
from activerl.uncertainty.protocol import UncertaintyDef


def uncertainty_map(task, model_def: UncertaintyDef, model_state, path: str | os.PathLike,
                    dataset: Transitions | None = None, resolution: int = 16, log_scale: bool = True,
                    max_points: int = 4000, title: str | None = None, seed: int = 0) -> Path:
    """Draw the map for a maze task (`task.layout`, `task.region`, optional `task.goal_xy`) and
    save it as a PNG at `path`. `dataset` (default: the task's offline data) is drawn as a random
    subsample of `max_points` positions. A log colour scale is the default: the pruned region is
    often 10-100x more uncertain than the data, and a linear scale hides the structure inside
    the data. Returns the path."""
    layout = task.layout
    gx, gy, u = uncertainty_grid(layout, model_def, model_state, resolution)
    finite = u[np.isfinite(u)]
    if log_scale:
        positive = finite[finite > 0]
        lo = float(np.percentile(positive, 1)) if len(positive) else 1e-6
        norm = LogNorm(vmin=lo, vmax=max(float(finite.max()), lo * 10))
        u = np.where(np.isfinite(u), np.maximum(u, lo), np.nan)
    else:
        norm = Normalize(vmin=float(finite.min()), vmax=float(finite.max()))

    nrows, ncols = layout.shape
    fig, ax = plt.subplots(figsize=(0.6 * ncols + 1.6, 0.6 * nrows + 0.6))
    draw_maze(ax, layout)
    xmin, xmax, ymin, ymax = layout.extent
    image = ax.imshow(np.ma.masked_invalid(u), origin="lower", extent=(xmin, xmax, ymin, ymax),
                      cmap="magma", norm=norm, interpolation="nearest", zorder=1)
    draw_region(ax, layout, task.region, color="tab:cyan", alpha=0.0)
    data = task.offline_dataset() if dataset is None else dataset
    if len(data):
        rng = np.random.default_rng(seed)
        pick = rng.choice(len(data), size=min(max_points, len(data)), replace=False)
        draw_positions(ax, data.observations[pick, :2], c="white", s=0.6, alpha=0.6)
        ax.scatter([], [], c="white", edgecolors="0.3", s=12, label=f"dataset positions ({len(pick)} drawn)")
    goal = getattr(task, "goal_xy", None)
    if goal is not None:
        draw_goal(ax, goal)
    name = getattr(model_state.config, "metric", None)
    label = f"{model_def.name} state uncertainty" + (f" ({name})" if name else "")
    fig.colorbar(image, ax=ax, fraction=0.035, pad=0.02, label=label + (", log scale" if log_scale else ""))
    ax.set_title(title or f"{getattr(task, 'name', layout.name)}: {label} at zero velocity", fontsize=9)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, 0.0), ncol=3, fontsize=7, frameon=False)
    path = Path(path)
    save_figure(fig, path)
    return path
