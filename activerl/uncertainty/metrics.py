"""Ensemble disagreement: how far the K members' outputs for one input are from each other.

The paper (Section "Representation-based Uncertainty Estimation", eq. 1) builds the matrix
S_ij = ||v_i - v_j||^2 over the K members' embeddings of one state (or state-action pair) and
takes its largest entry. Its metric ablation (Table "Uncertainty metric ablation") also uses
the mean and the minimum of S and the variance of the embeddings. Here:

    max   max_{i<j} S_ij                     (the paper's metric)
    mean  mean_{i<j} S_ij
    min   min_{i<j} S_ij
    var   sum_d Var_k(v_k,d)  with the population variance (ddof 0) across the K members

Only the K(K-1)/2 pairs i < j enter (the diagonal S_ii = 0 would make `min` always 0 and bias
`mean` down). Note: sum_{i<j} S_ij = K^2 * var, so `mean` = 2K/(K-1) * `var` exactly and the two
rank inputs identically; they differ only in scale.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

METRICS = ("max", "mean", "min", "var")


def check_metric(metric: str) -> str:
    if metric not in METRICS:
        raise ValueError(f"unknown uncertainty metric {metric!r}; known: {', '.join(METRICS)}")
    return metric


def disagreement(z: jax.Array, metric: str) -> jax.Array:
    """z [K, B, D] (member axis first) -> [B] disagreement per input. Needs K >= 2."""
    check_metric(metric)
    if z.ndim != 3:
        raise ValueError(f"Expect `z` of shape [K, B, D], actually: {z.shape}")
    k = z.shape[0]
    if k < 2:
        raise ValueError(f"disagreement needs at least 2 ensemble members, got K = {k}")
    if metric == "var":
        return jnp.var(z, axis=0).sum(-1)
    i, j = jnp.triu_indices(k, 1)
    sq = ((z[i] - z[j]) ** 2).sum(-1)  # [P, B], P = K(K-1)/2 member pairs
    if metric == "max":
        return sq.max(0)
    if metric == "mean":
        return sq.mean(0)
    return sq.min(0)
