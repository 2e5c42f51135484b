"""Where the collected data went: per run, the offline data, the collected positions coloured
by epoch and the chosen start states (the paper's collection figures)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from activerl.datasets.transitions import Transitions  # noqa: E402
from activerl.report.maze_plot import draw_goal, draw_maze, draw_positions, draw_region, save_figure  # noqa: E402


def _subsample(xy: np.ndarray, n: int, seed: int = 0) -> np.ndarray:
    if len(xy) <= n:
        return xy
    return xy[np.random.default_rng(seed).choice(len(xy), n, replace=False)]


def draw_collected(ax, collected: list[Transitions], cmap: str = "viridis") -> None:
    """Positions of each epoch's transitions (colour = epoch) and the trajectory starts (red)."""
    colours = plt.get_cmap(cmap)(np.linspace(0.0, 1.0, max(len(collected), 1)))
    for colour, t in zip(colours, collected, strict=False):
        if len(t):
            draw_positions(ax, t.observations[:, :2], s=1.5, alpha=0.6, c=[colour])
    starts = [t.observations[t.episode_starts(), :2] for t in collected if len(t)]
    if starts:
        s = np.concatenate(starts)
        ax.scatter(s[:, 0], s[:, 1], s=10, c="red", marker="o", edgecolors="none", zorder=7,
                   label="trajectory starts")


def collected_trajectories_figure(task, offline: Transitions, panels: list[tuple[str, list[Transitions]]],
                                  path, max_offline_points: int = 20_000) -> None:
    """One panel per run: offline data (grey), collected data by epoch, starts; maze tasks only."""
    if not hasattr(task, "layout"):
        raise ValueError(f"task {task.name!r} has no maze layout to draw trajectories on")
    fig, axes = plt.subplots(1, len(panels), figsize=(5 * len(panels), 5), squeeze=False)
    for ax, (title, collected) in zip(axes[0], panels, strict=True):
        draw_maze(ax, task.layout)
        draw_region(ax, task.layout, task.region, label=None)
        draw_positions(ax, _subsample(offline.observations[:, :2], max_offline_points), c="0.7", s=0.5)
        draw_collected(ax, collected)
        draw_goal(ax, task.goal_xy, label=None)
        n = sum(len(t) for t in collected)
        ax.set_title(f"{title}\n{n} collected steps, {len(collected)} epochs", fontsize=10)
    axes[0][0].legend(loc="lower left", fontsize=7)
    save_figure(fig, path)
