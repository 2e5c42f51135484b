"""A random walking-ant policy for tests of what drives the ant (no shipped weights needed)."""

import numpy as np

from activerl.datasets.transitions import DataSpec
from activerl.tasks.ant_walker_env import OBS_DIM
from activerl.tasks.behavior_policy import BehaviorPolicy


def tiny_walker_policy(obs_dim=OBS_DIM, seed=0):
    """A random 2x16 tanh-Gaussian MLP (what `BehaviorPolicy.from_sac` would give)."""
    rng = np.random.default_rng(seed)
    dims = [obs_dim, 16, 16, 16]
    layers = tuple((rng.normal(0, 0.3, (a, b)).astype(np.float32), np.zeros(b, np.float32))
                   for a, b in zip(dims[:-1], dims[1:], strict=True))
    spec = DataSpec(obs_dim=obs_dim, act_dim=8, action_low=(-1.0,) * 8, action_high=(1.0,) * 8,
                    obs_mean=(0.0,) * obs_dim, obs_std=(1.0,) * obs_dim)
    return BehaviorPolicy(layers=layers, spec=spec, normalize_obs=False, log_std_min=-20.0, log_std_max=2.0,
                          env="ant-walker", info={})
