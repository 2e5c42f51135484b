"""Summary statistics of learning curves: final / last-two / best scores over seeds, the
interquartile mean with a stratified bootstrap interval (as in rliable), and the paper's
"% fewer interactions" against the fine-tuning baseline."""

from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass(frozen=True)
class Curve:
    """Scores of one method on one task: [seeds, epochs] and the env steps of each epoch."""

    env_steps: np.ndarray  # [epochs]
    scores: np.ndarray  # [seeds, epochs] mean evaluation score of each seed at each epoch

    @property
    def mean(self) -> np.ndarray:
        return self.scores.mean(0)


def curve_from_runs(runs, key: str = "score_mean") -> Curve:
    """Stack the runs' metric `key` over epochs, keeping the epochs every seed has reached."""
    if not runs:
        raise ValueError("no runs to build a curve from")
    n = min(len(r.metrics) for r in runs)
    steps = [tuple(m["env_steps"] for m in r.metrics[:n]) for r in runs]
    if len(set(steps)) != 1:
        raise ValueError(f"runs of {runs[0].label} on {runs[0].task} disagree on env steps per epoch: "
                         f"{[str(r.path) for r in runs]}")
    scores = np.array([[m[key] if m.get(key) is not None else np.nan for m in r.metrics[:n]] for r in runs])
    return Curve(np.array(steps[0]), scores)


def final_score(c: Curve) -> np.ndarray:
    """Per seed: the score at the last epoch."""
    return c.scores[:, -1]


def last_two_score(c: Curve) -> np.ndarray:
    """Per seed: the mean of the last two epochs (damps epoch-to-epoch swings)."""
    return c.scores[:, -2:].mean(1)


def best_score(c: Curve) -> np.ndarray:
    """Per seed: the best epoch (optimistic: it selects on the evaluation itself)."""
    return c.scores.max(1)


def iqm(x: np.ndarray) -> float:
    """Interquartile mean: the mean of the middle 50% of the values (25% trimmed each side)."""
    v = np.sort(np.asarray(x, np.float64).ravel())
    n = len(v)
    if n == 0:
        return float("nan")
    lo, hi = n / 4, 3 * n / 4
    # fractional trimming, so the statistic is continuous in the data (rliable/scipy trim_mean
    # trims whole elements; with few runs this keeps every run's weight explicit)
    weights = np.clip(np.minimum(np.arange(1, n + 1), hi) - np.maximum(np.arange(n), lo), 0, 1)
    return float((weights * v).sum() / weights.sum())


def iqm_with_ci(scores_by_task: list[np.ndarray], reps: int = 2000, alpha: float = 0.05,
                seed: int = 0) -> tuple[float, float, float]:
    """IQM over all runs of all tasks, with a stratified bootstrap CI: seeds are resampled with
    replacement within each task. Returns (iqm, low, high)."""
    rng = np.random.default_rng(seed)
    pooled = np.concatenate([np.asarray(s, np.float64) for s in scores_by_task])
    stats = np.empty(reps)
    for b in range(reps):
        stats[b] = iqm(np.concatenate([s[rng.integers(0, len(s), len(s))] for s in scores_by_task]))
    return iqm(pooled), float(np.quantile(stats, alpha / 2)), float(np.quantile(stats, 1 - alpha / 2))


def steps_to_reach(c: Curve, target: float) -> float | None:
    """Env steps at the first epoch whose seed-mean score reaches `target` (None if never)."""
    hit = np.flatnonzero(c.mean >= target)
    return None if len(hit) == 0 else float(c.env_steps[hit[0]])


def fewer_interactions(method: Curve, baseline: Curve, min_gain: float = 1.0) -> float | None:
    """The paper's last column: how many fewer online steps (in %) `method` needs to first reach
    the best seed-mean score of `baseline`, relative to the steps `baseline` needed for it.
    None ("inconclusive", the paper's '-') when the baseline never improves on its offline
    score by at least `min_gain` normalised points (its "best" is then evaluation noise), or
    when `method` never reaches that score."""
    best = float(np.max(baseline.mean))
    if best - float(baseline.mean[0]) < min_gain:
        return None
    baseline_steps = steps_to_reach(baseline, best)
    method_steps = steps_to_reach(method, best)
    if not baseline_steps or method_steps is None:
        return None
    return 100.0 * (1.0 - method_steps / baseline_steps)
