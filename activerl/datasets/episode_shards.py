"""Resumable, parallel generation of an episode dataset, cut into shards of whole episodes.

A generator (the roundabout's, the antmaze's, the Go1's) runs episodes first .. first + E - 1 as
shard i (first = i * E) in one call of its `run_shard(index)`, which returns the shard's rows (each
of its `row_fields`, every episode's steps in order), `lengths` (steps per episode) and `outcomes`
(one string per episode) and depends on the index alone. `run_shards` writes each shard to
`work_dir/shard-<i>.npz` atomically and reads it back instead of running it again, so a killed
generation resumes where it stopped; with several workers shards run side by side in spawned
processes and are still counted in order. `assemble` takes the shards' rows in order, cut at the
dataset's size: the same arrays however many workers ran, however often it was stopped.
`open_work_dir` removes shards made with other settings (seed, generator version, shard size).
`generate_in_shards` is the whole of it for a generator: the work dir, the shards, the rows.
"""

from __future__ import annotations

import contextlib
import functools
import logging
import math
import os
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Protocol

import numpy as np

from activerl.files import atomic_write_json, atomic_write_with, read_json

SHARD_SETTINGS = "shards.json"  # in the work dir: the settings its shards were made with
# One thread per worker process: the environments are small numpy work that threads only slow down.
WORKER_ENV = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
_log = logging.getLogger(__name__)

# The rows every episode generator stores (simulator states at each row's observation).
ROW_FIELDS = ("observations", "next_observations", "actions", "rewards", "sim_states", "terminals",
              "timeouts")

# run_shard(index) -> (index, lengths, outcomes), the shard written to shard_path(work_dir, index)
RunShard = Callable[[int], tuple[int, np.ndarray, list[str]]]


class Tally(Protocol):
    """What `run_shards` fills: shards are counted in order until `full`."""

    shards: int  # shards counted so far

    @property
    def full(self) -> bool: ...

    def add(self, lengths: np.ndarray, outcomes: list[str]) -> None: ...


class OutcomeTally:
    """A `Tally` that takes the shards' episodes in order until they hold `num_samples` rows,
    counting the kept episodes (the cut last one included) by outcome and advancing `progress`
    (an `activerl.progress` reporter or None) by the rows kept. A generator whose data must not
    hold some episodes refuses them in a subclass (`check_episode`, `check_full`)."""

    def __init__(self, num_samples: int, progress=None):
        self.num_samples, self.progress = num_samples, progress
        self.kept = self.episodes = self.shards = 0
        self.outcomes: dict[str, int] = {}

    @property
    def full(self) -> bool:
        return self.kept >= self.num_samples

    def check_episode(self, episode: int, outcome: str) -> None:
        """Called for each episode the data keeps, before it is counted: `episode` is its index in
        the data (its `episode_ids`: the episodes are kept in order). Raise to refuse it."""

    def check_full(self) -> None:
        """Called once the tally is full, before the rows are assembled: raise if the episodes kept
        make the data unusable."""

    def add(self, lengths: np.ndarray, outcomes: list[str]) -> None:
        for length, ended in zip(lengths.tolist(), outcomes, strict=True):
            if self.full:
                break
            self.check_episode(self.episodes, ended)
            self.episodes += 1
            self.outcomes[ended] = self.outcomes.get(ended, 0) + 1
            if self.progress is not None:
                self.progress.advance(min(self.kept + length, self.num_samples) - self.kept)
            self.kept += length
        self.shards += 1


def fitted_shard_episodes(num_samples: int, horizon: int, most: int) -> int:
    """Episodes per shard: `most`, fewer for a dataset that fits in fewer episodes of a whole
    `horizon` (so a small one runs few episodes it will not keep)."""
    return max(1, min(most, math.ceil(num_samples / horizon)))


def checked_episodes_per_shard(num_samples: int, workers: int, horizon: int, episodes_per_shard: int | None,
                               most: int) -> int:
    """Episodes per shard for `num_samples` rows in episodes of up to `horizon` steps run by `workers`
    processes: `episodes_per_shard`, or where None `fitted_shard_episodes`'s; a ValueError naming
    the argument out of range."""
    if num_samples <= 0:
        raise ValueError(f"Expect `num_samples` to be positive, actually: {num_samples}")
    if workers < 1 or horizon < 1:
        raise ValueError(f"Expect `workers` and `horizon` to be at least 1, actually: {workers}, {horizon}")
    if episodes_per_shard is None:
        episodes_per_shard = fitted_shard_episodes(num_samples, horizon, most)
    if episodes_per_shard < 1:
        raise ValueError(f"Expect `episodes_per_shard` to be at least 1, actually: {episodes_per_shard}")
    return episodes_per_shard


def empty_rows(n: int, obs_dim: int, act_dim: int, sim_dim: int) -> dict[str, np.ndarray]:
    """`n` rows of each of `ROW_FIELDS` (observations and actions float32, simulator states
    float64), the flags False."""
    return {"observations": np.empty((n, obs_dim), np.float32),
            "next_observations": np.empty((n, obs_dim), np.float32),
            "actions": np.empty((n, act_dim), np.float32), "rewards": np.empty(n, np.float32),
            "sim_states": np.empty((n, sim_dim), np.float64),
            "terminals": np.zeros(n, bool), "timeouts": np.zeros(n, bool)}


def shard_path(work_dir: str | os.PathLike, index: int) -> Path:
    return Path(work_dir) / f"shard-{index:06d}.npz"


def write_shard(work_dir: str | os.PathLike, index: int, arrays: dict[str, np.ndarray]
                ) -> tuple[int, np.ndarray, list[str]]:
    """Write a shard's arrays atomically; returns what `RunShard` returns."""
    atomic_write_with(shard_path(work_dir, index), lambda p: np.savez(p, **arrays))
    return index, arrays["lengths"], arrays["outcomes"].tolist()


def read_shard(path: Path, episodes_per_shard: int, row_fields: Sequence[str]
               ) -> tuple[dict[str, np.ndarray] | None, str]:
    """(the shard's arrays, "") if the file reads and holds `episodes_per_shard` whole episodes,
    else (None, why not)."""
    try:
        with np.load(path) as z:
            arrays = {k: z[k] for k in z.files}
    # A damaged zip raises from anywhere in zipfile, zlib or numpy's header parser: each means the
    # same here, run the shard again.
    except Exception as e:
        return None, f"cannot be read ({type(e).__name__}: {e})"
    missing = sorted({*row_fields, "lengths", "outcomes"} - set(arrays))
    if missing:
        return None, f"has no field {', '.join(missing)}"
    lengths = arrays["lengths"]
    if len(lengths) != episodes_per_shard or len(arrays["outcomes"]) != episodes_per_shard:
        return None, f"holds {len(lengths)} episodes, expected {episodes_per_shard}"
    rows = {f: len(arrays[f]) for f in row_fields}
    if set(rows.values()) != {int(lengths.sum())}:
        return None, f"has rows {rows} for episodes of {int(lengths.sum())} steps in all"
    return arrays, ""


def open_work_dir(work_dir: Path, settings: dict) -> None:
    """Make `work_dir` hold shards of `settings`: shards made by other settings are removed."""
    work_dir.mkdir(parents=True, exist_ok=True)
    recorded = work_dir / SHARD_SETTINGS
    if recorded.is_file():
        try:
            old = read_json(recorded)
        except ValueError:
            old = None
        if old == settings:
            return
        stale = sorted(work_dir.glob("shard-*.npz"))
        _log.warning("%s records shards made by %s, not %s; removing its %d shards", recorded, old, settings,
                     len(stale))
        for path in stale:
            path.unlink()
    atomic_write_json(recorded, settings)


@contextlib.contextmanager
def _environ(updates: dict[str, str]):
    """`os.environ` with `updates` while the block runs (what spawned children inherit)."""
    old = {k: os.environ.get(k) for k in updates}
    os.environ.update(updates)
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def run_shards(tally: Tally, run_shard: RunShard, work_dir: Path, episodes_per_shard: int,
               row_fields: Sequence[str], workers: int) -> None:
    """Fill `tally` shard by shard: each read from `work_dir` if there, else run (in this process
    for one worker, else in `workers` spawned processes: `run_shard` must then pickle, a
    module-level function or a `functools.partial` of one)."""

    def stored(index: int) -> tuple[np.ndarray, list[str]] | None:
        path = shard_path(work_dir, index)
        if not path.is_file():
            return None
        arrays, problem = read_shard(path, episodes_per_shard, row_fields)
        if arrays is None:
            _log.warning("%s %s; running the shard again", path, problem)
            path.unlink()
            return None
        return arrays["lengths"], arrays["outcomes"].tolist()

    if workers == 1:
        while not tally.full:
            found = stored(tally.shards)
            tally.add(*(found if found is not None else run_shard(tally.shards)[1:]))
        return

    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    ready: dict[int, tuple] = {}  # shards read or finished, not yet counted (they finish out of order)
    running: set = set()
    index = 0
    # A worker that dies raises BrokenProcessPool here (multiprocessing.Pool would wait forever).
    # The pool starts its processes at submit, so the environment holds for the whole block.
    spawn = multiprocessing.get_context("spawn")
    with _environ(WORKER_ENV), ProcessPoolExecutor(workers, mp_context=spawn) as pool:
        while True:
            while tally.shards in ready and not tally.full:
                tally.add(*ready.pop(tally.shards))
            if tally.full:
                break  # a shard still running ends past the data: the pool waits for it, unused
            if len(running) < workers:  # a free worker: the next shard in order
                found = stored(index)
                if found is not None:
                    ready[index] = found
                else:
                    running.add(pool.submit(run_shard, index))
                index += 1
                continue
            finished, running = wait(running, return_when=FIRST_COMPLETED)
            for future in finished:
                i, lengths, outcomes = future.result()  # raises what the shard raised
                ready[i] = (lengths, outcomes)


def assemble(work_dir: Path, shards: int, num_samples: int, episodes_per_shard: int,
             empty_rows: dict[str, np.ndarray], label: str) -> dict[str, np.ndarray]:
    """Shards 0 .. shards - 1's rows in order, cut at `num_samples` (the cut episode gets a timeout
    on its last row), into `empty_rows` (`num_samples` rows of each field, `terminals` and
    `timeouts` among them), plus `episode_ids`. label: the dataset, for errors."""
    n = num_samples
    out = {**empty_rows, "episode_ids": np.empty(n, np.int64)}
    row_fields = tuple(empty_rows)
    row = 0
    for index in range(shards):
        path = shard_path(work_dir, index)
        arrays, problem = read_shard(path, episodes_per_shard, row_fields)
        if arrays is None:
            raise ValueError(f"{label}: shard {path} {problem}; delete it and generate again")
        lengths = arrays.pop("lengths")
        first = index * episodes_per_shard
        arrays["episode_ids"] = np.repeat(np.arange(first, first + len(lengths), dtype=np.int64), lengths)
        take = min(int(lengths.sum()), n - row)
        for field, column in out.items():
            column[row:row + take] = arrays[field][:take]
        row += take
    if row != n:
        raise AssertionError(f"{label}: shards 0-{shards - 1} hold {row} rows, expected {n}")
    if not (out["terminals"][-1] or out["timeouts"][-1]):
        out["timeouts"][-1] = True  # the cut last episode
    return out


def generate_in_shards(tally: OutcomeTally, run_shard: Callable[..., tuple[int, np.ndarray, list[str]]],
                       work_dir: str | os.PathLike | None, settings: dict, episodes_per_shard: int,
                       rows: Callable[[int], dict[str, np.ndarray]], workers: int, phase: str, label: str,
                       temp_prefix: str = "shards-") -> dict[str, np.ndarray]:
    """A generator's `tally.num_samples` rows, made in shards: `work_dir` opened for `settings`
    (`open_work_dir`; None: a temporary directory, removed afterwards), `phase` shown on
    `tally.progress`, each shard read back or run as `run_shard(index, work_dir=...)` until `tally`
    is full (`run_shards`), `tally.check_full()`, then the shards' rows in order (`assemble`, into
    `rows(num_samples)`, `empty_rows`'s). label: the data, named in errors."""
    if work_dir is None:
        with tempfile.TemporaryDirectory(prefix=temp_prefix) as tmp:
            return generate_in_shards(tally, run_shard, tmp, settings, episodes_per_shard, rows, workers,
                                      phase, label, temp_prefix)
    work_dir = Path(work_dir)
    open_work_dir(work_dir, settings)
    if tally.progress is not None:
        tally.progress.phase(phase, tally.num_samples)
    run_shards(tally, functools.partial(run_shard, work_dir=str(work_dir)), work_dir, episodes_per_shard,
               ROW_FIELDS, workers)
    tally.check_full()
    return assemble(work_dir, tally.shards, tally.num_samples, episodes_per_shard, rows(tally.num_samples),
                    label)
