"""The Go1 terrain figure: the three terrains from above, and where each method's collected
trajectories went on the terrain it collected on (`go1-medium` for `go1-hard`).

A terrain is drawn as its height grid (`go1_terrain.make_terrain`) over the 7 x 7 cells, each cell
marked with its kind's letter (U = up-stair pyramid the robot climbs, D = pit it descends,
O = obstacles, R = uneven (rough), flat unmarked). Positions are the base's world (x, y) from a
run's compact summary (`RunDir.load_positions`; `Go1Task.trajectory_positions`), in metres with the
grid's corner at (0, 0).
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import TwoSlopeNorm  # noqa: E402

from activerl.experiment.run_dir import Positions  # noqa: E402
from activerl.report.maze_plot import draw_positions, save_figure  # noqa: E402
from activerl.report.trajectories import draw_collected, epoch_colorbar, subsample  # noqa: E402
from activerl.tasks.go1_terrain import BORDER, CELL, GRID, HORIZONTAL, LAYOUTS, Terrain, make_terrain  # noqa: E402

KIND_LETTERS = {"up": "U", "down": "D", "obstacles": "O", "uneven": "R", "flat": ""}
MARGIN = 2.0  # [m] of the flat border shown around the grid
EPOCH_CMAP = "viridis"  # as `trajectories.draw_collected`
HEIGHT_CMAP = "BrBG_r"  # brown = raised, green = sunk, white = ground level
PANEL = 4.0  # [inches] a panel's side


Extent = tuple[float, float, float, float]


def grid_heights(terrain: Terrain, margin: float = MARGIN) -> tuple[np.ndarray, Extent]:
    """The height samples over the grid plus `margin` metres of border, as imshow takes them:
    ([rows = y, cols = x] heights, (x0, x1, y0, y1) extent in world metres)."""
    lo = int(round((BORDER - margin) / HORIZONTAL))
    hi = int(round((BORDER + GRID * CELL + margin) / HORIZONTAL)) + 1
    block = terrain.heights[lo:hi, lo:hi]  # [ix, iy]
    return block.T, (-margin, GRID * CELL + margin, -margin, GRID * CELL + margin)


def draw_terrain(ax, terrain: Terrain, norm, labels: bool = True):
    """The height map, the cell grid and each cell's kind letter; returns the image (for a bar)."""
    heights, extent = grid_heights(terrain)
    image = ax.imshow(heights, origin="lower", extent=extent, cmap=HEIGHT_CMAP, norm=norm,
                      interpolation="nearest", zorder=0)
    for k in range(GRID + 1):
        ax.axhline(k * CELL, color="0.6", lw=0.3, zorder=1)
        ax.axvline(k * CELL, color="0.6", lw=0.3, zorder=1)
    if labels:
        for i in range(GRID):
            for j in range(GRID):
                letter = KIND_LETTERS[str(terrain.kinds[i, j])]
                if letter:
                    ax.text(i * CELL + 0.8, j * CELL + CELL - 0.8, letter, ha="left", va="top", fontsize=6,
                            color="0.15", zorder=2)
    ax.set_xlim(extent[0], extent[1])
    ax.set_ylim(extent[2], extent[3])
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    return image


def _counts(name: str) -> str:
    return ", ".join(f"{n} {k}" for k, n in LAYOUTS[name].items())


def terrain_figure(collection_terrain: str, offline_xy: np.ndarray | None,
                   panels: list[tuple[str, list[Positions]]], path, title: str,
                   terrains: tuple[str, ...] = tuple(LAYOUTS), max_offline_points: int = 20_000,
                   data_terrain: str | None = None) -> None:
    """Top row: `terrains` from above, the offline data's positions (grey) drawn on `data_terrain`
    if given (the terrain it was recorded on). Bottom row, one panel per (title, epochs'
    positions): the collection terrain with the offline positions and the collected paths coloured
    by epoch, their starts in red. With no panels, the top row alone."""
    built = {name: make_terrain(name) for name in (*terrains, collection_terrain)}
    extreme = max(float(np.abs(t.heights).max()) for t in built.values()) or 1.0
    norm = TwoSlopeNorm(vcenter=0.0, vmin=-extreme, vmax=extreme)
    columns = max(len(terrains), len(panels), 1)
    rows = 2 if panels else 1
    fig, axes = plt.subplots(rows, columns, figsize=(PANEL * columns, PANEL * rows + 0.8), squeeze=False,
                             layout="constrained")
    offline = (None if offline_xy is None
               else subsample(np.asarray(offline_xy, np.float32), max_offline_points))
    image = None
    for ax, name in zip(axes[0], terrains, strict=False):
        image = draw_terrain(ax, built[name], norm)
        ax.set_title(f"{name}\n{_counts(name)}", fontsize=9)
        if name == data_terrain and offline is not None:
            draw_positions(ax, offline, c="0.25", s=0.4, alpha=0.25)
            ax.set_title(f"{name}\n{_counts(name)}; the offline data ({len(offline_xy):,} steps)", fontsize=9)
    for ax in axes[0][len(terrains):]:
        ax.axis("off")
    if image is not None:
        fig.colorbar(image, ax=axes[0].tolist(), location="right", shrink=0.8, label="height [m]")
    if panels:
        most_epochs = max(len(epochs) for _, epochs in panels)
        for ax, (name, epochs) in zip(axes[1], panels, strict=False):
            draw_terrain(ax, built[collection_terrain], norm)
            if offline is not None:
                draw_positions(ax, offline, c="0.45", s=0.4, alpha=0.2)
            draw_collected(ax, epochs, cmap=EPOCH_CMAP, num_colours=most_epochs)  # one scale for every panel
            steps = sum(p.steps for p in epochs)
            ax.set_title(f"{name} on {collection_terrain}\n{steps:,} collected steps over "
                         f"{len(epochs)} epochs", fontsize=9)
        for ax in axes[1][len(panels):]:
            ax.axis("off")
        axes[1][0].legend(loc="lower left", fontsize=7)
        epoch_colorbar(fig, axes[1].tolist(), most_epochs, EPOCH_CMAP, location="right", shrink=0.8)
    fig.suptitle(title, fontsize=11)
    save_figure(fig, path)
