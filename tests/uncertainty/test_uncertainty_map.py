"""The maze uncertainty map: the grid covers the maze at the model's scores, walls are masked,
and the figure is written as a PNG."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from activerl.datasets.transitions import DataSpec, Transitions
from activerl.report.uncertainty_map import uncertainty_grid, uncertainty_map
from activerl.tasks.maze_layouts import LAYOUTS, PRUNE_REGIONS, MazeLayout, PruneRegion
from activerl.uncertainty import get_uncertainty_model

LAYOUT = LAYOUTS["medium"]


@dataclasses.dataclass
class FakeMazeTask:
    """Only what the map reads from a task."""

    layout: MazeLayout
    region: PruneRegion | None
    goal_xy: np.ndarray
    name: str = "maze2d-medium-easy"


def spec_and_data(n: int = 500) -> tuple[DataSpec, Transitions]:
    rng = np.random.default_rng(0)
    obs = np.concatenate([rng.uniform(-3, 3, (n, 2)), rng.normal(0, 1, (n, 2))], 1).astype(np.float32)
    act = rng.uniform(-1, 1, (n, 2)).astype(np.float32)
    t = Transitions(obs, act, np.zeros(n, np.float32), obs, np.zeros(n, bool), np.zeros(n, bool),
                    np.zeros(n, np.int64))
    return DataSpec.from_transitions(t), t


@pytest.fixture(scope="module")
def model():
    spec, data = spec_and_data()
    m = get_uncertainty_model("representation")
    return m, m.init(jax.random.PRNGKey(0), spec, m.config_cls(hidden=16, embed_dim=4)), data


def test_grid_matches_direct_scores_and_masks_walls(model):
    m, state, _ = model
    gx, gy, u = uncertainty_grid(LAYOUT, m, state, resolution=4)
    assert gx.shape == gy.shape == u.shape == (8 * 4, 8 * 4)
    walls = LAYOUT.in_wall(np.stack([gx, gy], -1))
    assert walls.any() and (~walls).any()
    assert np.all(np.isnan(u[walls])) and np.all(np.isfinite(u[~walls]))
    free = np.flatnonzero(~walls.ravel())[:50]
    obs = np.stack([gx.ravel()[free], gy.ravel()[free], np.zeros(50), np.zeros(50)], -1)
    np.testing.assert_allclose(u.ravel()[free], m.state_uncertainty(state, jnp.asarray(obs, jnp.float32)),
                               rtol=1e-5)


def test_map_is_written_as_png(model, tmp_path):
    m, state, data = model
    task = FakeMazeTask(LAYOUT, PRUNE_REGIONS["medium"]["easy"], LAYOUT.cell_to_xy(LAYOUT.goal_cell))
    path = uncertainty_map(task, m, state, tmp_path / "figs" / "map.png", dataset=data, resolution=4)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(path.parent.glob("*.tmp*"))


def test_non_maze_models_are_refused(model):
    m, _, _ = model
    spec = dataclasses.replace(spec_and_data()[0], obs_dim=11, obs_mean=(0.0,) * 11, obs_std=(1.0,) * 11)
    state = m.init(jax.random.PRNGKey(0), spec, m.config_cls(hidden=16, embed_dim=4))
    with pytest.raises(ValueError, match="obs_dim = 11"):
        uncertainty_grid(LAYOUT, m, state)
