"""Normalised scores: 100 * (R - R_random) / (R_expert - R_random), D4RL's definition."""

from __future__ import annotations

import numpy as np

from activerl.tasks.base import Task


def normalized_score(task: Task, returns, reference: str = "ours") -> np.ndarray:
    """`reference="ours"` uses the returns measured on our envs (benchmarks/reference_returns.py);
    `"d4rl"` uses D4RL's published ones (only to set numbers beside published tables)."""
    return task.normalized_score(returns, reference=reference)
