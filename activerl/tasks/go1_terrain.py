"""The Go1 tasks' terrains: legged_gym's 7 x 7 grid of heightfield cells, as a MuJoCo heightfield.

Grid (legged_gym `terrain.py` / isaacgym `terrain_utils`, with its constants): cells of 8 x 8 m,
a flat border of 25 m around the grid, heights sampled every 0.1 m and quantised to 0.005 m.
World coordinates: the grid's corner is at (0, 0); cell (i, j) covers x in [8i, 8i + 8] and
y in [8j, 8j + 8] (legged_gym's rows run along x), so its centre is (8i + 4, 8j + 4). Height sample
[ix, iy] of the raw grid lies at (0.1 ix - 25, 0.1 iy - 25), border included.

Cell kinds, all at one difficulty d (`DIFFICULTY`):
- `flat`: height 0.
- `up`: a stepped **pyramid the robot climbs**: steps 0.31 m wide and 0.05 + 0.18 d high (0.14 m at
  d = 0.5) rising towards a flat centre platform (9 steps, 1.26 m at d = 0.5). legged_gym calls
  this one "stairs down" (positive step height), named for its robots that spawn on the platform.
- `down`: the same stairs with negative height, a stepped **pit the robot descends** (legged_gym's
  "stairs up").
- `obstacles`: legged_gym's discrete obstacles: 20 rectangles of 1-2 m on a 0.4 m grid, each raised
  or sunk by one of +-h, +-h/2 with h = 0.05 + 0.2 d, the 3 m centre platform cleared.
- `uneven`: legged_gym's random uniform terrain (its "rough" ground): heights uniform in
  [-0.05, 0.05] m in 0.005 m steps on a 0.2 m grid, interpolated linearly to 0.1 m. Chosen over
  discrete obstacles because the paper names this kind apart from `go1-medium`'s obstacles.

Layouts (`LAYOUTS`): `go1-easy` all flat; `go1-medium` 5 up, 5 down, 5 obstacles, 34 flat;
`go1-hard` 5 flat, 19 up, 19 down, 6 uneven. Which cell gets which kind is a permutation drawn
with the terrain seed, which then draws the cells' random shapes in row-major order.

Note: a MuJoCo heightfield cannot hold legged_gym's vertical step faces (its trimesh moves
vertices onto them), so each step edge is a ramp over one 0.1 m sample.
"""

from __future__ import annotations

import dataclasses
import functools

import mujoco
import numpy as np

GRID = 7  # cells per side
CELL = 8.0  # [m] cell side
HORIZONTAL = 0.1  # [m] between height samples
VERTICAL = 0.005  # [m] height quantum
BORDER = 25.0  # [m] flat margin around the grid
DIFFICULTY = 0.5
TERRAIN_SEED = 0
PLATFORM = 3.0  # [m] side of the stairs' and the obstacles' flat centre
STEP_WIDTH = 0.31  # [m]

KINDS = ("flat", "up", "down", "obstacles", "uneven")
LAYOUTS: dict[str, dict[str, int]] = {
    "go1-easy": {"flat": 49},
    "go1-medium": {"up": 5, "down": 5, "obstacles": 5, "flat": 34},
    "go1-hard": {"flat": 5, "up": 19, "down": 19, "uneven": 6},
}


@dataclasses.dataclass(frozen=True)
class Terrain:
    """One layout built: each cell's kind and the raw height grid (metres)."""

    name: str
    kinds: np.ndarray  # [GRID, GRID] str: kinds[i, j] is cell (i, j)'s kind
    heights: np.ndarray  # [n, n] float64 [m]: heights[ix, iy] at (0.1 ix - BORDER, 0.1 iy - BORDER)

    def cell_centres(self, cells) -> np.ndarray:
        """World (x, y) of the centres of cells given by flat index i * GRID + j: [N] -> [N, 2]."""
        c = np.asarray(cells)
        if not np.issubdtype(c.dtype, np.integer) or np.any((c < 0) | (c >= GRID * GRID)):
            raise ValueError(f"{self.name}: cells must be integers in [0, {GRID * GRID}), got {c.tolist()}")
        return np.stack([c // GRID, c % GRID], axis=-1) * CELL + CELL / 2

    def cell_kind(self, xy) -> str:
        """The kind of the cell under world point (x, y); the border counts as flat."""
        i, j = (int(np.floor(v / CELL)) for v in xy)
        return str(self.kinds[i, j]) if 0 <= i < GRID and 0 <= j < GRID else "flat"

    @functools.cached_property
    def lowest_of_three(self) -> np.ndarray:
        """[n * n] flat: each sample's minimum with its +x and +y neighbours (`sample`'s lookup)."""
        h = self.heights
        low = h.copy()
        low[:-1, :-1] = np.minimum(np.minimum(h[:-1, :-1], h[1:, :-1]), h[:-1, 1:])
        return low.ravel()

    def sample(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """legged_gym's height lookup at world points (x, y) (arrays of one shape): the sample at
        ((p + border) / 0.1) truncated, the index clipped to the grid, taking the lowest of it and
        its +x and +y neighbours."""
        n = self.heights.shape[0]
        # Truncating before the clip at 0 equals flooring there, as legged_gym's .long() does.
        ix = np.minimum(np.maximum(((x + BORDER) / HORIZONTAL).astype(np.intp), 0), n - 2)
        iy = np.minimum(np.maximum(((y + BORDER) / HORIZONTAL).astype(np.intp), 0), n - 2)
        return self.lowest_of_three[ix * n + iy]

    def highest_under(self, xy: np.ndarray, half_extent=(0.4, 0.3)) -> np.ndarray:
        """The highest sample within +-half_extent (a robot's footprint, axis-aligned) of each
        point [..., 2] -> [...]: where a body placed there would touch first."""
        n = self.heights.shape[0]
        xy = np.asarray(xy, dtype=np.float64)
        lo = np.clip(np.floor((xy - half_extent + BORDER) / HORIZONTAL).astype(np.intp), 0, n - 1)
        hi = np.clip(np.ceil((xy + half_extent + BORDER) / HORIZONTAL).astype(np.intp), 0, n - 1)
        flat_lo, flat_hi = lo.reshape(-1, 2), hi.reshape(-1, 2)
        out = np.array([self.heights[a[0]:b[0] + 1, a[1]:b[1] + 1].max()
                        for a, b in zip(flat_lo, flat_hi, strict=True)])
        return out.reshape(xy.shape[:-1])

    def add_to_spec(self, spec: mujoco.MjSpec, name: str = "terrain") -> mujoco.MjsGeom:
        """Add the grid to `spec` as a heightfield geom whose vertices lie exactly on the samples."""
        n = self.heights.shape[0]
        zmin, zmax = float(self.heights.min()), float(self.heights.max())
        zrange = max(zmax - zmin, VERTICAL)  # a flat field still needs a positive elevation scale
        half = (n - 1) * HORIZONTAL / 2  # MuJoCo spreads n vertices over [-half, half]
        hfield = spec.add_hfield(name=name, nrow=n, ncol=n, size=[half, half, zrange, 0.5])
        # MuJoCo's rows run along y and its columns along x: the transpose of the raw grid.
        hfield.userdata = ((self.heights - zmin) / zrange).T.ravel().tolist()
        return spec.worldbody.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_HFIELD, hfieldname=name,
                                       pos=[half - BORDER, half - BORDER, zmin])


def cell_pixels() -> int:
    return int(round(CELL / HORIZONTAL))


def stairs(step_height: float) -> np.ndarray:
    """isaacgym's pyramid_stairs_terrain in height units: rings of STEP_WIDTH, each one step higher
    (lower, for a negative step) than the ring around it, until the centre is under PLATFORM wide."""
    n, width, platform = cell_pixels(), int(STEP_WIDTH / HORIZONTAL), int(round(PLATFORM / HORIZONTAL))
    step = int(round(step_height / VERTICAL))
    z = np.zeros((n, n), dtype=np.int64)
    lo, hi, height = 0, n, 0
    while hi - lo > platform:
        lo, hi, height = lo + width, hi - width, height + step
        z[lo:hi, lo:hi] = height
    return z


def obstacles(rng: np.random.Generator, max_height: float, rectangles: int = 20, min_size: float = 1.0,
              max_size: float = 2.0) -> np.ndarray:
    """isaacgym's discrete_obstacles_terrain in height units."""
    n, platform = cell_pixels(), int(round(PLATFORM / HORIZONTAL))
    h = int(round(max_height / VERTICAL))
    heights = np.array([-h, -(h // 2), h // 2, h])
    sizes = np.arange(int(round(min_size / HORIZONTAL)), int(round(max_size / HORIZONTAL)), 4)
    z = np.zeros((n, n), dtype=np.int64)
    for _ in range(rectangles):
        w, l = rng.choice(sizes), rng.choice(sizes)
        i, j = rng.choice(np.arange(0, n - w, 4)), rng.choice(np.arange(0, n - l, 4))
        z[i:i + w, j:j + l] = rng.choice(heights)
    a, b = (n - platform) // 2, (n + platform) // 2
    z[a:b, a:b] = 0
    return z


def uneven(rng: np.random.Generator, amplitude: float = 0.05, step: float = 0.005,
           coarse: float = 0.2) -> np.ndarray:
    """isaacgym's random_uniform_terrain in height units: uniform heights on a `coarse` grid,
    bilinearly interpolated onto the cell's samples and rounded."""
    n = cell_pixels()
    lo, q = int(round(amplitude / VERTICAL)), int(round(step / VERTICAL))
    m = int(round(CELL / coarse))
    z_coarse = rng.choice(np.arange(-lo, lo + q, q), size=(m, m)).astype(np.float64)
    # Both grids span [0, CELL] end to end, as isaacgym's linspaces do.
    weights = np.stack([np.interp(np.linspace(0, 1, n), np.linspace(0, 1, m), np.eye(m)[k])
                        for k in range(m)], axis=1)  # [n, m]: row r interpolates sample r
    return np.rint(weights @ z_coarse @ weights.T).astype(np.int64)


def make_terrain(name: str, difficulty: float = DIFFICULTY, seed: int = TERRAIN_SEED) -> Terrain:
    """Build layout `name` (a key of `LAYOUTS`) at `difficulty` with terrain seed `seed`."""
    if name not in LAYOUTS:
        raise ValueError(f"unknown Go1 terrain {name!r}; known: {', '.join(LAYOUTS)}")
    if not 0.0 <= difficulty <= 1.0:
        raise ValueError(f"Expect `difficulty` in [0, 1], actually: {difficulty}")
    rng = np.random.default_rng(seed)
    counts = LAYOUTS[name]
    kinds = rng.permutation(np.array([k for k in KINDS for _ in range(counts.get(k, 0))]))
    kinds = kinds.reshape(GRID, GRID)
    n, border = cell_pixels(), int(round(BORDER / HORIZONTAL))
    raw = np.zeros((GRID * n + 2 * border + 1,) * 2, dtype=np.int64)
    for i in range(GRID):
        for j in range(GRID):
            kind = kinds[i, j]
            if kind == "flat":
                continue
            if kind == "up":
                cell = stairs(0.05 + 0.18 * difficulty)
            elif kind == "down":
                cell = stairs(-(0.05 + 0.18 * difficulty))
            elif kind == "obstacles":
                cell = obstacles(rng, 0.05 + 0.2 * difficulty)
            else:
                cell = uneven(rng)
            raw[border + i * n: border + (i + 1) * n, border + j * n: border + (j + 1) * n] = cell
    return Terrain(name=name, kinds=kinds, heights=raw * VERTICAL)
