from __future__ import annotations

import pytest

from activerl.tasks import get_task

# Small generated datasets (through Minari and back): hopper / walker2d episodes of random
# actions last ~20 steps, halfcheetah's 1000 (16 lockstep envs, so 16 episodes are generated).
SIZES = {"hopper": 1500, "walker2d": 1500, "halfcheetah": 2500}


@pytest.fixture(scope="session")
def random_task():
    """`random_task(env, subsample=False)` -> a task whose full dataset is small and generated once."""
    cache = {}

    def make(env: str, subsample: bool = False):
        name = f"{env}-random" + ("-30" if subsample else "")
        if name not in cache:
            cache[name] = get_task(name, num_samples=SIZES[env], seed=0)
        return cache[name]

    return make
