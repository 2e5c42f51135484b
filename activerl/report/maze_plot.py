"""Matplotlib helpers for maze figures, all in PointMaze (X, Y) coordinates.

Used by `activerl data show` (dataset coverage), the uncertainty maps and the dataset-evolution
figure. Each helper draws on a given `Axes`; `save_figure` writes a figure atomically.
"""

from __future__ import annotations

import os

import matplotlib

matplotlib.use("Agg")  # figures are files; no display is assumed

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402

from activerl.files import atomic_write_with  # noqa: E402
from activerl.tasks.maze_layouts import MazeLayout, PruneRegion  # noqa: E402


def draw_maze(ax: Axes, layout: MazeLayout, wall_color: str = "0.25", floor_color: str = "white") -> None:
    """Walls as filled unit cells; sets the axis limits to the map and an equal aspect."""
    xmin, xmax, ymin, ymax = layout.extent
    ax.add_patch(Rectangle((xmin, ymin), xmax - xmin, ymax - ymin, facecolor=floor_color,
                           edgecolor="none", zorder=0))
    walls = layout.walls
    for i, j in zip(*np.nonzero(walls), strict=True):
        cx, cy = layout.cell_to_xy((i, j))
        ax.add_patch(Rectangle((cx - 0.5, cy - 0.5), 1.0, 1.0, facecolor=wall_color,
                               edgecolor=wall_color, linewidth=0.5, zorder=3))
    ax.set_xlim(xmin, xmax)
    ax.set_ylim(ymin, ymax)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])


def region_mask(layout: MazeLayout, region: PruneRegion, resolution: int = 200) -> tuple[np.ndarray, ...]:
    """A grid over the map: (X, Y, inside) with `inside` True in the region and off the walls."""
    xmin, xmax, ymin, ymax = layout.extent
    nrows, ncols = layout.shape
    xs = np.linspace(xmin, xmax, max(ncols, 1) * resolution // max(nrows, ncols) + 1)
    ys = np.linspace(ymin, ymax, max(nrows, 1) * resolution // max(nrows, ncols) + 1)
    gx, gy = np.meshgrid(xs, ys)
    pts = np.stack([gx, gy], axis=-1)
    inside = region.contains(layout, pts) & ~layout.in_wall(pts)
    return gx, gy, inside


def draw_region(ax: Axes, layout: MazeLayout, region: PruneRegion | None, color: str = "tab:red",
                alpha: float = 0.15, label: str | None = "pruned region") -> None:
    """Shade the pruned region (clipped to the free cells) and outline it."""
    if region is None:
        return
    gx, gy, inside = region_mask(layout, region)
    if not inside.any():
        return
    ax.contourf(gx, gy, inside.astype(float), levels=[0.5, 1.5], colors=[color], alpha=alpha, zorder=1)
    ax.contour(gx, gy, inside.astype(float), levels=[0.5], colors=[color], linewidths=1.2, zorder=2)
    if label:
        ax.plot([], [], color=color, linewidth=1.2, label=f"{label} ({region.description}, D4RL coords)")


def draw_goal(ax: Axes, xy, color: str = "gold", label: str | None = "goal") -> None:
    """A star at the goal and the reward disc (radius 0.5, D4RL's sparse reward)."""
    x, y = np.asarray(xy, dtype=np.float64)[:2]
    ax.add_patch(plt.Circle((x, y), 0.5, facecolor=color, alpha=0.2, edgecolor=color, zorder=4))
    ax.scatter([x], [y], marker="*", s=220, c=color, edgecolors="black", linewidths=0.8, zorder=6,
               label=label)


def draw_positions(ax: Axes, xy, **scatter_kw) -> None:
    """Scatter of (X, Y) positions, e.g. a dataset's coverage; kwargs go to `ax.scatter`."""
    p = np.asarray(xy)
    if p.ndim != 2 or p.shape[1] < 2:
        raise ValueError(f"draw_positions expects [N, >=2] positions, got shape {p.shape}")
    kw = {"s": 1.0, "alpha": 0.3, "c": "tab:blue", "linewidths": 0, "zorder": 5, "rasterized": True}
    kw.update(scatter_kw)
    ax.scatter(p[:, 0], p[:, 1], **kw)


def save_figure(fig: Figure, path: str | os.PathLike, dpi: int = 150) -> None:
    """Write the figure atomically (tmp file, then rename) and close it."""
    try:
        atomic_write_with(path, lambda tmp: fig.savefig(tmp, dpi=dpi, bbox_inches="tight"))
    finally:
        plt.close(fig)
