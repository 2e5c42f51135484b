"""Clusters of the offline states, the regions a restricted agent travels to.

The paper's "fixed initial state distribution" variant (appendix, and Section 4 "Restricted
initial states"): a weighted undirected graph over the offline dataset's states, edge weight
exp(-||s_i - s_j||), edges below 1e-2 removed, clustered by the Louvain modularity heuristic
(Blondel et al. 2008). A travel target is then a random state of the cluster nearest to the most
uncertain candidate start.

    nodes:   a seeded subsample of `sample_size` offline states, standardised by the offline
             mean / std (so no coordinate dominates the distances)
    edges:   each node to its `num_neighbors` nearest nodes (symmetrised), weight
             exp(-distance / length_scale); weights < `min_weight` are dropped
    labels:  `networkx.community.louvain_communities(graph, seed=seed)`, communities ordered by
             their smallest node index so the labels are reproducible

Note: the paper's graph is complete (every pair of ~100K states) before sparsification; here
only k-nearest-neighbour edges exist, so the graph stays O(n k) and Louvain runs in seconds.
The kernel is the paper's exp(-d) (Section 4), with a length scale (1 = the paper) in
standardised units. A state that loses all its edges still gets a cluster (its own).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import networkx as nx
import numpy as np
from scipy.spatial import cKDTree

from activerl.datasets.scaling import fit_statistics, standardise
from activerl.files import atomic_write_with


@dataclasses.dataclass(frozen=True)
class StartClusterConfig:
    # States subsampled (without replacement) from the offline data as graph nodes.
    sample_size: int = 20_000
    # k of the k-nearest-neighbour graph.
    num_neighbors: int = 10
    # Edge weight exp(-||s_i - s_j|| / length_scale) on standardised states (the paper: 1).
    length_scale: float = 1.0
    # Edges lighter than this are removed (the paper: 1e-2).
    min_weight: float = 1e-2
    # Louvain's resolution (networkx's default 1; < 1 favours larger clusters).
    resolution: float = 1.0

    def validate(self) -> None:
        for name in ("sample_size", "num_neighbors"):
            if getattr(self, name) < 1:
                raise ValueError(f"Expect `StartClusterConfig.{name}` >= 1, actually: {getattr(self, name)}")
        for name in ("length_scale", "resolution"):
            if not getattr(self, name) > 0:
                raise ValueError(
                    f"Expect `StartClusterConfig.{name}` to be positive, actually: {getattr(self, name)}"
                )
        if not 0.0 <= self.min_weight < 1.0:
            raise ValueError(f"Expect `StartClusterConfig.min_weight` in [0, 1), actually: {self.min_weight}")


def knn_graph(points: np.ndarray, num_neighbors: int, length_scale: float, min_weight: float) -> nx.Graph:
    """The distance-weighted k-nearest-neighbour graph of `points` [n, d]; every point is a node."""
    n = len(points)
    graph = nx.Graph()
    graph.add_nodes_from(range(n))
    k = min(num_neighbors, n - 1)
    if k < 1:
        return graph
    dist, idx = cKDTree(points).query(points, k=k + 1)  # [n, k + 1]; column 0 is the point itself
    weights = np.exp(-dist[:, 1:] / length_scale)  # [n, k]
    rows = np.repeat(np.arange(n), k)
    keep = weights.ravel() >= min_weight
    graph.add_weighted_edges_from(zip(rows[keep].tolist(), idx[:, 1:].ravel()[keep].tolist(),
                                      weights.ravel()[keep].tolist(), strict=True))
    return graph


@dataclasses.dataclass(frozen=True, eq=False)
class StartClusters:
    states: np.ndarray  # [n, obs_dim] the graph's nodes, raw observations
    labels: np.ndarray  # [n] int64 cluster of each node, 0 .. num_clusters - 1
    mean: np.ndarray  # [obs_dim] standardisation of the distances
    std: np.ndarray  # [obs_dim]

    def __post_init__(self):
        if self.states.ndim != 2 or self.labels.shape != (len(self.states),):
            raise ValueError(f"Expect `states` [n, obs_dim] and `labels` [n], actually: "
                             f"{self.states.shape} and {self.labels.shape}")
        # Built once per instance: the tree answers every nearest-node query.
        object.__setattr__(self, "_tree", cKDTree(self._standardise(self.states)))

    @property
    def num_clusters(self) -> int:
        return int(self.labels.max()) + 1 if len(self.labels) else 0

    def _standardise(self, obs: np.ndarray) -> np.ndarray:
        return standardise(np.asarray(obs, np.float64), self.mean, self.std)

    def nearest_node(self, obs: np.ndarray) -> int:
        obs = np.asarray(obs, np.float64)
        if obs.shape != (self.states.shape[1],):
            raise ValueError(
                f"Expect an observation of shape ({self.states.shape[1]},), actually: {obs.shape}")
        return int(self._tree.query(self._standardise(obs))[1])

    def cluster_of(self, obs: np.ndarray) -> int:
        """The cluster of the node nearest to `obs`."""
        return int(self.labels[self.nearest_node(obs)])

    def members(self, label: int) -> np.ndarray:
        return np.flatnonzero(self.labels == label)

    def sample_target(self, candidate: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, int]:
        """A uniformly random node of the cluster nearest to `candidate`: (state, cluster)."""
        label = self.cluster_of(candidate)
        node = int(rng.choice(self.members(label)))
        return self.states[node].copy(), label

    # --- files ---
    def save(self, path: str | Path) -> None:
        atomic_write_with(path, lambda p: np.savez(p, states=self.states, labels=self.labels,
                                                   mean=self.mean, std=self.std))

    @staticmethod
    def load(path: str | Path) -> StartClusters:
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"no start clusters at {path}")
        z = np.load(path)
        missing = {"states", "labels", "mean", "std"} - set(z.files)
        if missing:
            raise ValueError(f"{path} is not a start-clusters file: missing {sorted(missing)}")
        return StartClusters(z["states"], z["labels"].astype(np.int64), z["mean"], z["std"])


def cluster_states(observations: np.ndarray, config: StartClusterConfig, seed: int) -> StartClusters:
    """Subsample, build the graph and run Louvain; `seed` fixes the subsample and Louvain."""
    config.validate()
    obs = np.asarray(observations, np.float64)
    if obs.ndim != 2 or len(obs) == 0:
        raise ValueError(f"Expect observations of shape [N >= 1, obs_dim], actually: {obs.shape}")
    rng = np.random.default_rng(seed)
    n = min(config.sample_size, len(obs))
    nodes = np.sort(rng.choice(len(obs), size=n, replace=False))
    mean, std = fit_statistics(obs)  # of all offline states, as the learners' spec (in float64 here)
    points = standardise(obs[nodes], mean, std)
    graph = knn_graph(points, config.num_neighbors, config.length_scale, config.min_weight)
    communities = nx.community.louvain_communities(graph, weight="weight", resolution=config.resolution,
                                                   seed=int(rng.integers(2**31)))
    labels = np.full(n, -1, np.int64)
    for label, members in enumerate(sorted(communities, key=min)):
        labels[list(members)] = label
    return StartClusters(obs[nodes].astype(np.float32), labels, mean, std)
