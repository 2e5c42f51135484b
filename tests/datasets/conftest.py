from __future__ import annotations

import pytest

from activerl.tasks.maze_generator import generate_maze2d
from activerl.tasks.maze_layouts import LAYOUTS


@pytest.fixture(scope="session")
def medium_stream():
    """20k transitions of the medium-maze generator, seed 0, horizon 600."""
    return generate_maze2d(LAYOUTS["medium"], 20_000, seed=0, horizon=600, progress=False)
