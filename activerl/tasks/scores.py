"""Normalised scores: 100 * (R - R_random) / (R_expert - R_random), D4RL's definition, and the file
of the reference returns measured on our own envs (`benchmarks/reference_returns.py` writes it)."""

from __future__ import annotations

import functools
import importlib.resources
import json

import numpy as np

from activerl.tasks.base import Task

REFERENCE_RETURNS_FILE = "reference_returns.json"


@functools.lru_cache(maxsize=1)
def reference_file() -> dict:
    """`activerl/tasks/reference_returns.json`, read once."""
    path = importlib.resources.files("activerl.tasks") / REFERENCE_RETURNS_FILE
    if not path.is_file():
        raise FileNotFoundError(f"{path} is missing; run `python benchmarks/reference_returns.py`")
    return json.loads(path.read_text())


def normalized_score(task: Task, returns, reference: str = "ours") -> np.ndarray:
    """`reference="ours"` uses the returns measured on our envs (benchmarks/reference_returns.py);
    `"d4rl"` uses D4RL's published ones (only to set numbers beside published tables)."""
    return task.normalized_score(returns, reference=reference)
