"""Summary statistics of learning curves: final / last-two / best scores over seeds, our own
interquartile mean, probability of improvement and score distribution with a stratified bootstrap
interval (rliable's definitions: the report's fallback where rliable is not installed, see
`aggregates`), and the paper's "% fewer interactions" against the fine-tuning baseline."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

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
    """Interquartile mean by rliable's definition (`rliable.metrics.aggregate_iqm`, which is
    `scipy.stats.trim_mean(x, 0.25)` over all the values): int(n / 4) whole values are dropped from
    each end, so with n not a multiple of 4 slightly more than the middle half is averaged."""
    v = np.sort(np.asarray(x, np.float64).ravel())
    cut = len(v) // 4
    return float("nan") if len(v) == 0 else float(v[cut:len(v) - cut].mean())


def improvement_probability(x_by_task: list[np.ndarray], y_by_task: list[np.ndarray]) -> float:
    """P(X > Y), rliable's `probability_of_improvement`: per task the chance that a run of X scores
    above a run of Y, ties counting half (the Mann-Whitney U over n_x * n_y), averaged over tasks."""
    per_task = []
    for x, y in zip(x_by_task, y_by_task, strict=True):
        x, y = np.asarray(x, np.float64)[:, None], np.asarray(y, np.float64)[None, :]
        per_task.append(((x > y).sum() + 0.5 * (x == y).sum()) / (x.size * y.size))
    return float(np.mean(per_task))


def score_distribution(scores_by_task: list[np.ndarray], taus: np.ndarray) -> np.ndarray:
    """Per threshold tau, the fraction of all runs of all tasks scoring above it (rliable's
    `score_distributions`, the performance profile)."""
    pooled = np.concatenate([np.asarray(s, np.float64) for s in scores_by_task])
    return (pooled[None, :] > np.asarray(taus, np.float64)[:, None]).mean(1)


def stratified_bootstrap_interval(statistic: Callable[..., float | np.ndarray],
                                  samples: list[list[np.ndarray]], reps: int = 2000, alpha: float = 0.05,
                                  seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """The percentile interval of `statistic(*samples)` under rliable's stratified bootstrap: each
    sample is a list of per-task score arrays, and every array's runs are resampled with
    replacement on their own (within the task, independently between samples)."""
    rng = np.random.default_rng(seed)

    def resample(by_task: list[np.ndarray]) -> list[np.ndarray]:
        return [s[rng.integers(0, len(s), len(s))] for s in by_task]

    stats = np.array([statistic(*(resample(by_task) for by_task in samples)) for _ in range(reps)])
    return np.quantile(stats, alpha / 2, axis=0), np.quantile(stats, 1 - alpha / 2, axis=0)


def iqm_with_ci(scores_by_task: list[np.ndarray], reps: int = 2000, alpha: float = 0.05,
                seed: int = 0) -> tuple[float, float, float]:
    """IQM over all runs of all tasks, with a stratified bootstrap CI: seeds are resampled with
    replacement within each task. Returns (iqm, low, high)."""
    scores_by_task = [np.asarray(s, np.float64) for s in scores_by_task]
    lo, hi = stratified_bootstrap_interval(lambda tasks: iqm(np.concatenate(tasks)), [scores_by_task],
                                           reps, alpha, seed)
    return iqm(np.concatenate(scores_by_task)), float(lo), float(hi)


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
