"""Maze figures of where the collected data went: per run, the offline data, the collected
positions coloured by epoch and the trajectory starts (the paper's collection figures), and
the paper's dataset-evolution figure (offline data, uncertainty map, this epoch's
trajectories, everything collected so far, for a few epochs)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.cm import ScalarMappable  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402
from matplotlib.colors import BoundaryNorm, LogNorm  # noqa: E402

from activerl.experiment.run_dir import Positions  # noqa: E402
from activerl.report.maze_plot import (  # noqa: E402
    draw_goal,
    draw_maze,
    draw_positions,
    draw_region,
    save_figure,
)
from activerl.tasks.base import MazeView  # noqa: E402


def subsample(xy: np.ndarray, n: int, seed: int = 0) -> np.ndarray:
    if len(xy) <= n:
        return xy
    return xy[np.random.default_rng(seed).choice(len(xy), n, replace=False)]


def _base(ax, view: MazeView, offline_xy: np.ndarray | None, max_points: int) -> None:
    """The maze, its pruned region, the goal and `offline_xy` (in the layout's frame already)."""
    draw_maze(ax, view.layout)
    draw_region(ax, view.layout, view.region, label=None)
    if offline_xy is not None:
        draw_positions(ax, subsample(offline_xy, max_points), c="0.7", s=0.5)
    draw_goal(ax, view.goal_xy, label=None)


def _in_layout(view: MazeView, epochs: list[Positions]) -> list[Positions]:
    return [p._replace(xy=view.layout_xy(p.xy)) if len(p.xy) else p for p in epochs]


def maze_view_of(task) -> MazeView:
    view = task.maze_view()
    if view is None:
        raise ValueError(f"task {task.name!r} has no maze layout to draw trajectories on")
    return view


def draw_collected(ax, epochs: list[Positions], cmap: str = "viridis", starts: bool = True,
                   num_colours: int | None = None) -> None:
    """The path of each epoch's trajectories (colour = epoch) and the trajectory starts (red).
    A path joins the positions the run's summary kept (each trajectory's start and every k-th
    step after it, a few hundredths of a maze unit apart), so it reads as the dense trail of
    every step would. The colours spread over `num_colours` epochs (default: these), so panels
    of runs with fewer epochs share one scale."""
    colours = plt.get_cmap(cmap)(np.linspace(0.0, 1.0, max(num_colours or len(epochs), 1)))
    for colour, p in zip(colours, epochs, strict=False):
        if len(p.xy):
            paths = np.split(p.xy, np.flatnonzero(p.starts)[1:])
            ax.add_collection(LineCollection(paths, colors=[colour], linewidths=1.0, alpha=0.6, zorder=5,
                                             rasterized=True))
    if starts:
        s = [p.xy[p.starts] for p in epochs if len(p.xy)]
        if s:
            s = np.concatenate(s)
            ax.scatter(s[:, 0], s[:, 1], s=10, c="red", marker="o", edgecolors="none", zorder=7,
                       label="trajectory starts")


def epoch_colorbar(fig, axes, num_epochs: int, cmap: str = "viridis", **kwargs):
    """A colour bar of epochs 1..num_epochs, one step each, as `draw_collected` colours them."""
    norm = BoundaryNorm(np.arange(0.5, num_epochs + 1.5), plt.get_cmap(cmap).N)
    bar = fig.colorbar(ScalarMappable(norm=norm, cmap=cmap), ax=axes,
                       label="epoch of the collected trajectory", **kwargs)
    bar.set_ticks(range(1, num_epochs + 1))
    return bar


def collected_trajectories_figure(task, offline_xy: np.ndarray, panels: list[tuple[str, list[Positions]]],
                                  path, max_offline_points: int = 20_000) -> None:
    """One panel per run: offline data (grey), collected data by epoch, starts (red); positions
    as the task gives them (`Task.positions`), drawn in its maze view's frame."""
    view = maze_view_of(task)
    fig, axes = plt.subplots(1, len(panels), figsize=(5 * len(panels), 5), squeeze=False)
    for ax, (title, epochs) in zip(axes[0], panels, strict=True):
        _base(ax, view, view.layout_xy(offline_xy), max_offline_points)
        draw_collected(ax, _in_layout(view, epochs))
        n = sum(p.steps for p in epochs)
        ax.set_title(f"{title}\n{n} collected steps over {len(epochs)} epochs", fontsize=10)
    axes[0][0].legend(loc="lower left", fontsize=7)
    save_figure(fig, path)


def _draw_grid(ax, view: MazeView, grid: np.ndarray, resolution: int) -> None:
    xmin, xmax, ymin, ymax = view.layout.extent
    finite = grid[np.isfinite(grid)]
    positive = finite[finite > 0]
    lo = float(np.percentile(positive, 1)) if len(positive) else 1e-6
    norm = LogNorm(vmin=lo, vmax=max(float(finite.max()) if len(finite) else lo * 10, lo * 10))
    ax.imshow(np.ma.masked_invalid(np.maximum(grid, lo)), origin="lower", extent=(xmin, xmax, ymin, ymax),
              cmap="magma", norm=norm, interpolation="nearest", zorder=1)


def dataset_evolution_figure(task, offline_xy: np.ndarray, epochs: list[Positions],
                             grids: list[tuple[np.ndarray, int] | None], show: list[int], path, title: str,
                             max_points: int = 10_000) -> None:
    """Rows = the epochs in `show` (1-based). Columns: the agent's data before that epoch
    (offline + collected so far), the uncertainty map its agent used (the model after the
    previous epoch; grids[e - 1]), the trajectories collected that epoch, and everything
    collected up to and including it. Without any grid among them (a task whose uncertainty
    is not a function of the position alone: antmaze) the map's column is left out."""
    view = maze_view_of(task)
    wanted = show
    show = [e for e in show if 1 <= e <= len(epochs)]
    if not show:
        raise ValueError(f"no epoch of {wanted} exists; the run has {len(epochs)} epochs")
    epochs = _in_layout(view, epochs)
    offline_xy = view.layout_xy(offline_xy)
    shown_grids = [grids[e - 1] if e - 1 < len(grids) else None for e in show]
    with_map = any(g is not None for g in shown_grids)
    columns = 4 if with_map else 3
    fig, axes = plt.subplots(len(show), columns, figsize=(4 * columns, 4 * len(show)), squeeze=False)
    for row, e, grid in zip(axes, show, shown_grids, strict=True):
        before = [p.xy for p in epochs[: e - 1]]
        data = np.concatenate([offline_xy, *before]) if before else offline_xy
        _base(row[0], view, data, max_points)
        row[0].set_title(f"epoch {e}: the agent's data", fontsize=10)
        if with_map:
            _base(row[1], view, None, max_points)
            if grid is not None:
                _draw_grid(row[1], view, *grid)
            row[1].set_title(f"epoch {e}: state uncertainty (log)" if grid is not None
                             else f"epoch {e}: no uncertainty grid kept", fontsize=10)
        this, upto = row[columns - 2], row[columns - 1]
        _base(this, view, None, max_points)
        draw_collected(this, [epochs[e - 1]], cmap="autumn")
        this.set_title(f"epoch {e}: collected ({epochs[e - 1].steps} steps)", fontsize=10)
        _base(upto, view, None, max_points)
        draw_collected(upto, epochs[:e], starts=False)
        upto.set_title(f"epochs 1-{e}: all collected", fontsize=10)
    fig.suptitle(title, fontsize=12)
    save_figure(fig, path)
