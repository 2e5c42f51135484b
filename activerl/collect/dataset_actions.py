"""Exploration rule "dataset": the action the offline data took at the data state nearest to where
the agent is (the paper's action-selection ablation, "actions from the offline dataset").

Our reading of the paper's phrase: state-conditioned, so the ablation asks whether the uncertainty
choice beats replaying what the behaviour policy did in the same place (not actions drawn from the
data's action marginal, which ignore the state and are close to the "uniform" arm on wide data).
Nearness is Euclidean in the offline data's standardised observations (the learners' input scale,
so no coordinate dominates by its units), over the offline rows only: the agent's own collected
actions are never replayed. A k-d tree (scipy's, built once per agent) answers each step's query.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from activerl.datasets.transitions import DataSpec, Transitions


class DatasetActions:
    """`action(obs)`: the offline action at the offline state nearest `obs`."""

    def __init__(self, offline: Transitions, spec: DataSpec):
        if len(offline) == 0:
            raise ValueError(f"{offline.source}: exploration rule 'dataset' needs offline data; it has none")
        self.mean = np.asarray(spec.obs_mean, np.float64)
        self.std = np.asarray(spec.obs_std, np.float64)
        self.actions = np.asarray(offline.actions, np.float32)
        self.tree = cKDTree(self._standardise(offline.observations))

    def _standardise(self, obs) -> np.ndarray:
        return (np.asarray(obs, np.float64) - self.mean) / self.std

    def nearest(self, obs) -> int:
        """Row index of the offline state nearest `obs` [obs_dim]."""
        _, i = self.tree.query(self._standardise(obs))
        return int(i)

    def action(self, obs) -> np.ndarray:
        return self.actions[self.nearest(obs)]
