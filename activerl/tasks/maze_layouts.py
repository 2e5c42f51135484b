"""Maze2d layouts (D4RL's, identical to Gymnasium-Robotics' PointMaze maps), the D4RL goal
cells, the pruning regions, and the conversion between the two coordinate systems.

Coordinates:
- D4RL: cell (row i, col j) is centred at world (x, y) = (i, j); so x is a row, y a column.
- PointMaze (scale 1): the same cell is centred at (X, Y) = (j - ncols/2 + 0.5, nrows/2 - i - 0.5).
The map between them is affine, so a region "x > a" in D4RL is "Y < nrows/2 - 0.5 - a" here.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np

# 1 = wall, 0 = free. Row 0 is the top row of the printed map.
U_MAZE = (
    "#####",
    "#GOO#",
    "###O#",
    "#OOO#",
    "#####",
)
MEDIUM_MAZE = (
    "########",
    "#OO##OO#",
    "#OO#OOO#",
    "##OOO###",
    "#OO#OOO#",
    "#O#OO#O#",
    "#OOO#OG#",
    "########",
)
LARGE_MAZE = (
    "############",
    "#OOOO#OOOOO#",
    "#O##O#O#O#O#",
    "#OOOOOO#OOO#",
    "#O####O###O#",
    "#OO#O#OOOOO#",
    "##O#O#O#O###",
    "#OO#OOO#OGO#",
    "############",
)


@dataclasses.dataclass(frozen=True)
class MazeLayout:
    name: str  # "umaze", "medium", "large"
    rows: tuple[str, ...]

    @property
    def walls(self) -> np.ndarray:
        """[nrows, ncols] bool, True where a wall cell is."""
        return np.array([[c == "#" for c in row] for row in self.rows])

    @property
    def shape(self) -> tuple[int, int]:
        return len(self.rows), len(self.rows[0])

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(xmin, xmax, ymin, ymax) of the whole map in PointMaze coordinates, outer walls included."""
        nrows, ncols = self.shape
        return -ncols / 2, ncols / 2, -nrows / 2, nrows / 2

    @property
    def goal_cell(self) -> tuple[int, int]:
        for i, row in enumerate(self.rows):
            if "G" in row:
                return i, row.index("G")
        raise ValueError(f"maze {self.name} has no goal cell")

    @property
    def free_cells(self) -> list[tuple[int, int]]:
        """Empty cells and the goal cell, in row-major order (D4RL's reset locations)."""
        w = self.walls
        return [(i, j) for i in range(w.shape[0]) for j in range(w.shape[1]) if not w[i, j]]

    def maze_map(self) -> list[list[int]]:
        """The map as Gymnasium-Robotics' `maze_map` argument (0 free, 1 wall)."""
        return [[1 if c == "#" else 0 for c in row] for row in self.rows]

    # --- coordinate conversion ---
    def cell_to_xy(self, cells) -> np.ndarray:
        """(row, col) -> PointMaze (X, Y) of the cell centre; works on [..., 2] arrays."""
        c = np.asarray(cells, dtype=np.float64)
        nrows, ncols = self.shape
        return np.stack([c[..., 1] - ncols / 2 + 0.5, nrows / 2 - c[..., 0] - 0.5], axis=-1)

    def xy_to_d4rl(self, xy) -> np.ndarray:
        """PointMaze (X, Y) -> D4RL world (x, y) = (row, col) coordinates, continuous."""
        p = np.asarray(xy, dtype=np.float64)
        nrows, ncols = self.shape
        return np.stack([nrows / 2 - 0.5 - p[..., 1], p[..., 0] + ncols / 2 - 0.5], axis=-1)

    def d4rl_to_xy(self, d) -> np.ndarray:
        """D4RL world (x, y) -> PointMaze (X, Y)."""
        q = np.asarray(d, dtype=np.float64)
        nrows, ncols = self.shape
        return np.stack([q[..., 1] - ncols / 2 + 0.5, nrows / 2 - 0.5 - q[..., 0]], axis=-1)

    def xy_to_cell(self, xy) -> np.ndarray:
        """PointMaze (X, Y) -> integer (row, col) of the containing cell."""
        return np.floor(self.xy_to_d4rl(xy) + 0.5).astype(np.int64)

    def in_wall(self, xy, radius: float = 0.0) -> np.ndarray:
        """True where a ball of `radius` centred at xy overlaps a wall cell or leaves the maze."""
        p = np.asarray(xy, dtype=np.float64).reshape(-1, 2)  # any [..., 2] input
        w = self.walls
        nrows, ncols = self.shape
        hit = np.zeros(len(p), bool)
        offsets = [(0.0, 0.0)] if radius == 0 else [
            (dx, dy) for dx in (-radius, 0.0, radius) for dy in (-radius, 0.0, radius)
        ]
        for dx, dy in offsets:
            cell = self.xy_to_cell(p + np.array([dx, dy]))
            inside = (cell[:, 0] >= 0) & (cell[:, 0] < nrows) & (cell[:, 1] >= 0) & (cell[:, 1] < ncols)
            r = np.clip(cell[:, 0], 0, nrows - 1)
            c = np.clip(cell[:, 1], 0, ncols - 1)
            hit |= ~inside | w[r, c]
        return hit.reshape(np.shape(xy)[:-1])


LAYOUTS = {
    "umaze": MazeLayout("umaze", U_MAZE),
    "medium": MazeLayout("medium", MEDIUM_MAZE),
    "large": MazeLayout("large", LARGE_MAZE),
}


@dataclasses.dataclass(frozen=True)
class PruneRegion:
    """A region of the maze removed from the offline data, stated in D4RL coordinates."""

    name: str  # "easy", "medium", "hard"
    description: str  # the rule in D4RL coordinates, e.g. "x > 5.2 and y > 7"
    contains_d4rl: Callable[[np.ndarray, np.ndarray], np.ndarray]  # (x, y) -> bool

    def contains(self, layout: MazeLayout, xy) -> np.ndarray:
        """True where a PointMaze position lies inside the region."""
        d = layout.xy_to_d4rl(xy)
        return np.asarray(self.contains_d4rl(d[..., 0], d[..., 1]), bool)


# From the reference implementation (notes/reference-implementation.md), D4RL x = row, y = col.
PRUNE_REGIONS: dict[str, dict[str, PruneRegion]] = {
    "large": {
        "easy": PruneRegion("easy", "x > 5.2 and y > 7", lambda x, y: (x > 5.2) & (y > 7)),
        "medium": PruneRegion("medium", "y > 6.2", lambda x, y: y > 6.2),
        "hard": PruneRegion("hard", "y > 3.4", lambda x, y: y > 3.4),
    },
    "medium": {
        "easy": PruneRegion("easy", "x > 4 and y > 4.5", lambda x, y: (x > 4) & (y > 4.5)),
        "medium": PruneRegion("medium", "y > 4", lambda x, y: y > 4),
        "hard": PruneRegion("hard", "y > 2", lambda x, y: y > 2),
    },
    "umaze": {
        "easy": PruneRegion("easy", "x < 1.5 and y < 2", lambda x, y: (x < 1.5) & (y < 2)),
        "medium": PruneRegion("medium", "x < 2", lambda x, y: x < 2),
        "hard": PruneRegion("hard", "x < 2.5 or y > 2", lambda x, y: (x < 2.5) | (y > 2)),
    },
}
