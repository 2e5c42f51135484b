"""The report's aggregates over the tasks x seeds of a task family: the interquartile mean, the
probability of improvement of one method over another and the performance profile, each with a
95% stratified-bootstrap percentile interval (seeds resampled within each task).

rliable (the `sweep` / `dev` extras) computes them where it imports: `library.get_interval_estimates`
with `metrics.aggregate_iqm` / `metrics.probability_of_improvement`, and
`library.create_performance_profile`. Where it does not, `stats` computes the same definitions with
the same bootstrap. rliable wants a [runs, tasks] matrix, so as many seeds on every task; where a
method's tasks have different numbers of seeds, each task's seeds go to rliable as an array of their
own (its `StratifiedIndependentBootstrap`, which resamples every array on its own), so every seed
counts and the IQM and profile are over all runs pooled.

rliable draws its resamples from numpy's global generator whatever `random_state` it is given, so
each estimate seeds that generator with `SEED` (and restores it after): a report rebuilt from the
same runs shows the same intervals.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
from importlib import metadata

import numpy as np

from activerl.report.stats import (
    improvement_probability,
    iqm_with_ci,
    score_distribution,
    stratified_bootstrap_interval,
)

REPS = 2000  # bootstrap resamples (rliable's default of 50,000 takes minutes per report)
SEED = 0
CONFIDENCE = 0.95


@dataclasses.dataclass(frozen=True)
class Estimate:
    value: float
    low: float
    high: float


def rliable_modules():
    """rliable's (library, metrics) modules, or None where it cannot be imported."""
    return _import_rliable()[0]


@functools.cache
def _import_rliable():
    """(modules, '') or (None, why not): imported once, it takes seconds (arch, statsmodels)."""
    try:
        from rliable import library, metrics
    except Exception as e:  # absent, or a dependency that fails to import (arch 7 under pandas 3)
        return None, f"{type(e).__name__}: {e}"
    return (library, metrics), ""


def backend_line() -> str:
    """One sentence for the report: what computed its aggregates, and how."""
    how = (f"{CONFIDENCE:.0%} stratified-bootstrap percentile intervals (seeds resampled within each "
           f"task, {REPS} resamples, seed {SEED})")
    if rliable_modules() is not None:
        return (f"Aggregates (IQM, probability of improvement, performance profiles): rliable "
                f"{metadata.version('rliable')}, {how}; a method whose tasks have different numbers of "
                "seeds has each task's seeds resampled as an array of their own, every seed kept.")
    reason = _import_rliable()[1]
    return (f"Aggregates (IQM, probability of improvement, performance profiles): activerl's own "
            f"implementation of rliable's definitions, {how}; rliable is not usable here ({reason}).")


@contextlib.contextmanager
def _seeded():
    state = np.random.get_state()
    np.random.seed(SEED)
    try:
        yield
    finally:
        np.random.set_state(state)


def _columns(per_task: list[np.ndarray]) -> list[np.ndarray]:
    return [np.asarray(s, np.float64).ravel() for s in per_task]


def _matrix(per_task: list[np.ndarray]) -> np.ndarray | None:
    """The [runs, tasks] matrix of the tasks' per-seed scores, None where their seed counts differ."""
    cols = _columns(per_task)
    return np.stack(cols, axis=1) if len({len(c) for c in cols}) == 1 else None


def _interval(library, samples, func) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """rliable's point estimate and interval of `func` on `samples` (a matrix or a list of arrays)."""
    with _seeded():
        point, interval = library.get_interval_estimates({"x": samples}, func, reps=REPS,
                                                         confidence_interval_size=CONFIDENCE)
    return np.asarray(point["x"]), np.asarray(interval["x"][0]), np.asarray(interval["x"][1])


def iqm_estimate(per_task: list[np.ndarray]) -> Estimate:
    """IQM over all runs of all tasks (per_task: one array of per-seed scores per task)."""
    modules = rliable_modules()
    if modules is None:
        return Estimate(*iqm_with_ci(_columns(per_task), REPS, 1 - CONFIDENCE, SEED))
    library, metrics = modules
    matrix = _matrix(per_task)
    if matrix is not None:
        point, lo, hi = _interval(library, matrix, lambda m: np.array([metrics.aggregate_iqm(m)]))
    else:
        point, lo, hi = _interval(library, _columns(per_task),
                                  lambda *cols: np.array([metrics.aggregate_iqm(np.concatenate(cols))]))
    return Estimate(float(point[0]), float(lo[0]), float(hi[0]))


def improvement_estimate(x_per_task: list[np.ndarray], y_per_task: list[np.ndarray]) -> Estimate:
    """P(X > Y): the chance that a run of X beats a run of Y on a task, averaged over tasks (the
    runs of X and of Y are resampled independently)."""
    if len(x_per_task) != len(y_per_task):
        raise ValueError(f"X has {len(x_per_task)} tasks and Y {len(y_per_task)}: they must be the same")
    modules = rliable_modules()
    xs, ys = _columns(x_per_task), _columns(y_per_task)
    if modules is None:
        lo, hi = stratified_bootstrap_interval(improvement_probability, [xs, ys], REPS, 1 - CONFIDENCE, SEED)
        return Estimate(improvement_probability(xs, ys), float(lo), float(hi))
    library, metrics = modules
    x, y = _matrix(xs), _matrix(ys)
    if x is not None and y is not None:
        point, lo, hi = _interval(library, [x, y],
                                  lambda a, b: np.array([metrics.probability_of_improvement(a, b)]))
    else:
        n = len(xs)

        def per_task_mean(*cols):
            return np.array([np.mean([metrics.probability_of_improvement(a[:, None], b[:, None])
                                      for a, b in zip(cols[:n], cols[n:], strict=True)])])

        point, lo, hi = _interval(library, [*xs, *ys], per_task_mean)
    return Estimate(float(point[0]), float(lo[0]), float(hi[0]))


def performance_profile(per_task: list[np.ndarray], taus: np.ndarray) -> tuple[np.ndarray, ...]:
    """(profile, low, high) at each threshold in `taus`: the fraction of runs scoring above it."""
    modules = rliable_modules()
    cols = _columns(per_task)
    if modules is None:
        lo, hi = stratified_bootstrap_interval(lambda c: score_distribution(c, taus), [cols], REPS,
                                               1 - CONFIDENCE, SEED)
        return score_distribution(cols, taus), lo, hi
    library, _ = modules
    matrix = _matrix(cols)
    if matrix is not None:
        with _seeded():
            profiles, cis = library.create_performance_profile({"x": matrix}, taus, reps=REPS,
                                                               confidence_interval_size=CONFIDENCE)
        return np.asarray(profiles["x"]), np.asarray(cis["x"][0]), np.asarray(cis["x"][1])
    return _interval(library, cols, lambda *c: library.score_distributions(np.concatenate(c), taus))
