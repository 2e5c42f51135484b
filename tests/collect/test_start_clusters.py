"""Louvain clusters over a kNN graph of the offline states ("reach" start rule)."""

import numpy as np
import pytest

from activerl.collect.start_clusters import StartClusterConfig, StartClusters, cluster_states, knn_graph


def blobs(n=300, seed=0):
    rng = np.random.default_rng(seed)
    return np.concatenate([rng.normal(0.0, 0.1, (n, 3)), rng.normal(5.0, 0.1, (n, 3))]).astype(np.float32)


def test_two_separated_blobs_never_share_a_cluster_and_every_state_has_one():
    x = blobs()
    c = cluster_states(x, StartClusterConfig(sample_size=400, num_neighbors=8), seed=0)
    assert len(c.states) == len(c.labels) == 400
    assert c.labels.min() == 0 and set(c.labels) == set(range(c.num_clusters))
    first = c.states[:, 0] < 2.5
    assert first.any() and (~first).any()
    assert not set(c.labels[first]) & set(c.labels[~first])
    # every node is one of the given states
    assert {tuple(s) for s in c.states} <= {tuple(s) for s in x}


def test_clustering_is_seeded():
    x = blobs()
    cfg = StartClusterConfig(sample_size=200)
    a, b, other = cluster_states(x, cfg, 1), cluster_states(x, cfg, 1), cluster_states(x, cfg, 2)
    assert np.array_equal(a.states, b.states) and np.array_equal(a.labels, b.labels)
    assert not np.array_equal(a.states, other.states)


def test_edges_below_min_weight_are_dropped():
    # three close points and one 10 units away: its edges weigh exp(-9.8) < 1e-2
    points = np.array([[0.0], [0.1], [0.2], [10.0]])
    g = knn_graph(points, num_neighbors=3, length_scale=1.0, min_weight=1e-2)
    assert set(g.nodes) == {0, 1, 2, 3} and g.degree(3) == 0
    assert all(w >= 1e-2 for _, _, w in g.edges(data="weight"))
    assert g[0][1]["weight"] == pytest.approx(np.exp(-0.1))
    dense = knn_graph(points, num_neighbors=3, length_scale=1.0, min_weight=0.0)
    assert dense.degree(3) == 3  # the threshold, not the kNN, removed them
    # an isolated state still gets a cluster of its own (standardised, 40 is ~2.4 from the rest)
    cfg = StartClusterConfig(num_neighbors=2, length_scale=0.25)
    c = cluster_states(np.array([[0.0], [0.05], [0.1], [0.15], [40.0]]), cfg, 0)
    far = c.labels[np.argmax(c.states[:, 0])]
    assert np.sum(c.labels == far) == 1


def test_target_is_a_member_of_the_cluster_nearest_the_candidate(tmp_path):
    c = cluster_states(blobs(), StartClusterConfig(sample_size=300), seed=0)
    rng = np.random.default_rng(0)
    for candidate in (np.array([6.0, 6.0, 6.0]), np.array([-1.0, 0.0, 0.3])):
        target, label = c.sample_target(candidate, rng)
        assert label == c.labels[c.nearest_node(candidate)]
        assert any(np.array_equal(target, c.states[i]) for i in c.members(label))
    c.save(tmp_path / "clusters.npz")
    again = StartClusters.load(tmp_path / "clusters.npz")
    assert np.array_equal(again.labels, c.labels) and again.cluster_of(target) == c.cluster_of(target)


@pytest.mark.parametrize("bad, field", [
    (dict(sample_size=0), "sample_size"), (dict(num_neighbors=0), "num_neighbors"),
    (dict(min_weight=1.0), "min_weight"), (dict(length_scale=0.0), "length_scale"),
])
def test_bad_cluster_config_names_the_field(bad, field):
    with pytest.raises(ValueError, match=field):
        cluster_states(blobs(10), StartClusterConfig(**bad), 0)
