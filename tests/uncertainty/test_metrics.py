"""The disagreement metrics against values worked out by hand and a direct numpy computation."""

import itertools

import jax.numpy as jnp
import numpy as np
import pytest

from activerl.uncertainty.metrics import METRICS, disagreement

# 3 members, 2 inputs, 2-D embeddings: z[k, b] is member k's embedding of input b.
Z = np.array([
    [[0.0, 0.0], [1.0, 0.0]],
    [[1.0, 0.0], [1.0, 1.0]],
    [[0.0, 2.0], [1.0, 3.0]],
])
# Input 0: S01 = 1, S02 = 4, S12 = 5.  Input 1: S01 = 1, S02 = 9, S12 = 4.
# var: input 0 -> Var_x = 2/9, Var_y = 8/9; input 1 -> Var_x = 0, Var_y = 14/9.
BY_HAND = {
    "max": [5.0, 9.0],
    "mean": [10 / 3, 14 / 3],
    "min": [1.0, 1.0],
    "var": [10 / 9, 14 / 9],
}


@pytest.mark.parametrize("metric", METRICS)
def test_three_members_by_hand(metric):
    np.testing.assert_allclose(disagreement(jnp.asarray(Z), metric), BY_HAND[metric], rtol=1e-6)


def numpy_disagreement(z: np.ndarray, metric: str) -> np.ndarray:
    k = z.shape[0]
    out = []
    for b in range(z.shape[1]):
        if metric == "var":
            out.append(z[:, b].var(0).sum())
            continue
        s = [((z[i, b] - z[j, b]) ** 2).sum() for i, j in itertools.combinations(range(k), 2)]
        out.append({"max": max, "min": min, "mean": np.mean}[metric](s))
    return np.array(out)


@pytest.mark.parametrize("metric", METRICS)
def test_random_embeddings_match_numpy(metric):
    z = np.random.default_rng(0).normal(size=(5, 7, 4))
    np.testing.assert_allclose(disagreement(jnp.asarray(z), metric), numpy_disagreement(z, metric),
                               rtol=1e-5)


def test_mean_is_a_rescaled_var():
    z = np.random.default_rng(1).normal(size=(5, 11, 3))
    k = z.shape[0]
    np.testing.assert_allclose(disagreement(jnp.asarray(z), "mean"),
                               2 * k / (k - 1) * disagreement(jnp.asarray(z), "var"), rtol=1e-5)


def test_identical_members_agree_fully():
    z = jnp.tile(jnp.arange(6.0).reshape(1, 3, 2), (4, 1, 1))
    for metric in METRICS:
        np.testing.assert_allclose(disagreement(z, metric), 0.0)


def test_bad_inputs_are_named():
    with pytest.raises(ValueError, match="unknown uncertainty metric 'median'; known: max, mean, min, var"):
        disagreement(jnp.asarray(Z), "median")
    with pytest.raises(ValueError, match="at least 2"):
        disagreement(jnp.asarray(Z[:1]), "max")
    with pytest.raises(ValueError, match=r"\[K, B, D\]"):
        disagreement(jnp.asarray(Z[0]), "max")
