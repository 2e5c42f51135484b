"""Evidence on real maze data: a pruned maze2d-large-hard dataset (60k generated transitions,
about 6k left after pruning). States inside the removed region must score clearly higher than
the data's states, and adding transitions from part of the region and refitting must lower the
uncertainty there."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from activerl.datasets.replay_buffer import ReplayBuffer
from activerl.datasets.transforms import prune_region
from activerl.datasets.transitions import DataSpec
from activerl.tasks.maze_generator import generate_maze2d
from activerl.tasks.maze_layouts import LAYOUTS, PRUNE_REGIONS
from activerl.uncertainty import get_uncertainty_model

LAYOUT = LAYOUTS["large"]
REGION = PRUNE_REGIONS["large"]["hard"]  # D4RL y > 3.4: every column right of the fourth
# Small and short so the test is quick. Measured margins (init seeds 0 and 7): the region's median
# is 8.7-8.8x (representation) and 14-19x (dynamics) the data's 90th percentile; after the
# refit the band's median is 0.12-0.13x (representation) and 0.03-0.04x (dynamics) the control's.
STEPS = 800
CONFIGS = {
    "representation": dict(hidden=64, embed_dim=32, batch_size=128, recent_fraction=0.5),
    "dynamics": dict(hidden=(64, 64), batch_size=128, recent_fraction=0.5),
}


def inside(obs: np.ndarray) -> np.ndarray:
    return REGION.contains(LAYOUT, obs[:, :2])


@pytest.fixture(scope="module")
def maze():
    full = generate_maze2d(LAYOUT, 60_000, seed=0, horizon=800, progress=False)
    offline = prune_region(full, inside, "hard")
    in_region = inside(full.observations)
    col = LAYOUT.xy_to_d4rl(full.observations[:, :2])[:, 1]
    band = np.flatnonzero(in_region & (col < 5.5))  # the region's first two columns (4 and 5)
    rng = np.random.default_rng(0)
    return {
        "offline": offline,
        "spec": DataSpec.from_transitions(offline),
        "region_states": full.observations[rng.choice(np.flatnonzero(in_region), 2000, replace=False)],
        "data_states": offline.observations[rng.choice(len(offline), 2000, replace=False)],
        "added": full.select(band[:3000]),  # what an agent would collect in the band
        "band_probe": full.observations[band[3000:][::3][:1000]],  # other states of the band
    }


@pytest.fixture(scope="module")
def fitted(maze):
    """name -> (model, buffer with room for the added data, state fit on the offline data)."""
    cache = {}

    def get(name):
        if name not in cache:
            model = get_uncertainty_model(name)
            buffer = ReplayBuffer.from_transitions(maze["offline"], extra_capacity=len(maze["added"]))
            state = model.init(jax.random.PRNGKey(0), maze["spec"], model.config_cls(**CONFIGS[name]))
            state, _ = model.fit(state, buffer.arrays(), STEPS, jax.random.PRNGKey(1))
            cache[name] = (model, buffer, state)
        return cache[name]

    return get


def test_pruning_left_the_region_empty(maze):
    assert len(maze["offline"]) > 3000
    assert not inside(maze["offline"].observations).any()
    assert not inside(maze["offline"].next_observations).any()


@pytest.mark.parametrize("name", CONFIGS)
def test_pruned_region_scores_above_the_data(name, maze, fitted):
    model, _, state = fitted(name)
    u_region = np.asarray(model.state_uncertainty(state, jnp.asarray(maze["region_states"])))
    u_data = np.asarray(model.state_uncertainty(state, jnp.asarray(maze["data_states"])))
    assert np.median(u_region) > np.percentile(u_data, 90), (np.median(u_region), np.percentile(u_data, 90))


@pytest.mark.parametrize("name", CONFIGS)
def test_uncertainty_falls_where_data_is_added(name, maze, fitted):
    model, buffer, state = fitted(name)
    probe = jnp.asarray(maze["band_probe"])
    # the control refit sees the same number of extra steps, without the new data
    control, _ = model.fit(state, buffer.arrays(), STEPS, jax.random.PRNGKey(2))
    grown = ReplayBuffer.from_transitions(maze["offline"], extra_capacity=len(maze["added"]))
    grown.add(maze["added"])  # marks it recent: half of each refit batch comes from it
    refit, _ = model.fit(state, grown.arrays(), STEPS, jax.random.PRNGKey(2))
    u_control = np.median(model.state_uncertainty(control, probe))
    u_refit = np.median(model.state_uncertainty(refit, probe))
    assert u_refit < 0.3 * u_control, (u_refit, u_control)
    u_before = np.median(model.state_uncertainty(state, probe))
    assert u_refit < u_before
