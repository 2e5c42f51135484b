"""The roundabout's offline data: the route expert from the south entry, to the north or east exit.

As the paper's CARLA data: an expert enters the roundabout from the south and leaves by the
east exit (+1) or the north exit (0), never by the west one (+5, the goal the data must not show).
Episode k asks the expert (`RouteExpert`, noiseless) for `exits[k % len(exits)]`; the env
(`RoundaboutDrivingEnv(traffic=True, start_noise=True)`) draws the ego's start on the south entry
from `START_NOISE` and highway-env's IDM traffic from the episode's reset seed. Episodes run to
their end (exit, crash, off the road or 25 s); they are kept in order until they hold
`num_samples` transitions, and the last one is cut to the exact size with `timeouts` on its last
row. `sim_states[t]` is the scene (`activerl.tasks.roundabout_state`) at `observations[t]`.

Episode k's reset seed is the k-th draw of a generator seeded by `seed`, and the env is reset with
it (a fresh env per shard), so an episode depends on `seed` and k alone. The work is cut into
shards of `episodes_per_shard` episodes (shard i = episodes i*E .. i*E + E - 1), each run in one
process and written to `work_dir/shard-<i>.npz` atomically; shards already there are read rather
than run again, so a killed generation resumes where it stopped, and `workers` processes run
shards side by side. The dataset is the shards' episodes in order, cut at `num_samples`: the same
arrays however many workers ran, however many times it was stopped, and whatever the shard size.

Two checks stop a generation with `ExpertDataError` naming the episode or the counts: an episode
that leaves by the west exit, and an expert that crashes in `MAX_CRASH_FRACTION` of the episodes or
more. Both look only at the episodes the dataset keeps (a shard's episodes past the cut are not
data). The same seed gives byte-identical arrays.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import tempfile
from pathlib import Path

import numpy as np

from activerl.datasets.transitions import Transitions
from activerl.files import atomic_write_json, atomic_write_with, read_json
from activerl.tasks.roundabout_env import EXIT_NODES, OBS_DIM, RoundaboutDrivingEnv
from activerl.tasks.roundabout_expert import RouteExpert
from activerl.tasks.roundabout_state import STATE_DIM

GENERATOR_VERSION = 1  # bump when the generator's output for a seed changes
DATA_EXITS = ("north", "east")  # the exits the expert is asked for, alternating
FORBIDDEN_EXIT = "west"  # the goal: never in the data
MAX_CRASH_FRACTION = 0.01  # the expert must crash in fewer episodes than this
# The env the data is driven in: the task's MDP (activerl.tasks.roundabout.ENV_KWARGS, a test checks).
DEFAULT_ENV_KWARGS = {"traffic": True, "start_noise": True}
# At most ~3,000 transitions, ~20 s on one core: what a kill can lose per worker.
SHARD_EPISODES = 50
SHARD_SETTINGS = "shards.json"  # in the work dir: the settings its shards were made with
# One thread per worker process: the env is small numpy work that threads only slow down.
WORKER_ENV = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
# A shard's arrays: rows of its episodes, plus one `lengths` and `outcomes` entry per episode.
ROW_FIELDS = ("observations", "next_observations", "actions", "rewards", "sim_states", "terminals",
              "timeouts")
_log = logging.getLogger(__name__)


class ExpertDataError(ValueError):
    """The generated data breaks what the task needs of it (a west exit, too many crashes)."""


def outcome(info: dict) -> str:
    """How an episode ended, from its last step's info: the exit's name, "crashed", "off_road" or
    "timed_out" (the env truncates every episode that nothing else ends)."""
    if info["exit"]:
        return info["exit"]
    if info["crashed"]:
        return "crashed"
    return "off_road" if info["off_road"] else "timed_out"


def episode_seeds(seed: int, first: int, count: int) -> list[int]:
    """The reset seeds of episodes first .. first + count - 1: draws of one generator seeded by
    `seed`, one per episode in order (drawn one at a time, as the episodes always were)."""
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    draws = [int(rng.integers(2**31)) for _ in range(first + count)]
    return draws[first:]


def _empty_rows(n: int) -> dict[str, np.ndarray]:
    """`n` rows of each of `ROW_FIELDS`, the flags False."""
    return {"observations": np.empty((n, OBS_DIM), np.float32),
            "next_observations": np.empty((n, OBS_DIM), np.float32),
            "actions": np.empty((n, 2), np.float32), "rewards": np.empty(n, np.float32),
            "sim_states": np.empty((n, STATE_DIM), np.float64),
            "terminals": np.zeros(n, bool), "timeouts": np.zeros(n, bool)}


def run_episodes(env: RoundaboutDrivingEnv, seeds: list[int], first: int,
                 exits: tuple[str, ...]) -> dict[str, np.ndarray]:
    """Episodes first, first + 1, ... (episode k reset with seeds[k - first], the expert asked for
    exits[k % len(exits)]), each run to its end: their rows (`ROW_FIELDS`), with `lengths` and
    `outcomes` per episode."""
    horizon = env.horizon
    size = len(seeds) * horizon  # room for every episode to run its whole horizon
    rows = _empty_rows(size)
    obs, next_obs, actions, rewards, sims = (rows[f] for f in ROW_FIELDS[:5])
    lengths, outcomes = [], []
    kept = 0
    for k, reset_seed in enumerate(seeds, start=first):
        o, _ = env.reset(seed=reset_seed)
        expert = RouteExpert(env, exits[k % len(exits)])
        expert.reset()
        for t in range(kept, kept + horizon):
            obs[t], sims[t] = o, env.sim_state()
            actions[t] = expert.act()
            o, rewards[t], terminated, truncated, info = env.step(actions[t])
            next_obs[t] = o
            if terminated or truncated:
                break
        rows["terminals"][t], rows["timeouts"][t] = terminated, not terminated
        lengths.append(t + 1 - kept)
        outcomes.append(outcome(info))
        kept = t + 1
    return {**{f: a[:kept] for f, a in rows.items()}, "lengths": np.array(lengths, np.int64),
            "outcomes": np.array(outcomes)}


def shard_path(work_dir: str | os.PathLike, index: int) -> Path:
    return Path(work_dir) / f"shard-{index:06d}.npz"


def generate_shard(index: int, seed: int, episodes_per_shard: int, exits: tuple[str, ...],
                   env_kwargs: dict, work_dir: str | os.PathLike) -> tuple[int, np.ndarray, list[str]]:
    """Run shard `index` in a fresh env and write it to `shard_path(work_dir, index)` (atomically);
    returns (index, its episodes' lengths, their outcomes)."""
    first = index * episodes_per_shard
    arrays = run_episodes(RoundaboutDrivingEnv(**env_kwargs), episode_seeds(seed, first, episodes_per_shard),
                          first, exits)
    atomic_write_with(shard_path(work_dir, index), lambda p: np.savez(p, **arrays))
    return index, arrays["lengths"], arrays["outcomes"].tolist()


def read_shard(path: Path, episodes_per_shard: int) -> tuple[dict[str, np.ndarray] | None, str]:
    """(the shard's arrays, "") if the file reads and holds `episodes_per_shard` whole episodes,
    else (None, why not)."""
    try:
        with np.load(path) as z:
            arrays = {k: z[k] for k in z.files}
    # A damaged zip raises from anywhere in zipfile, zlib or numpy's header parser: each means the
    # same here, run the shard again.
    except Exception as e:
        return None, f"cannot be read ({type(e).__name__}: {e})"
    missing = sorted({*ROW_FIELDS, "lengths", "outcomes"} - set(arrays))
    if missing:
        return None, f"has no field {', '.join(missing)}"
    lengths = arrays["lengths"]
    if len(lengths) != episodes_per_shard or len(arrays["outcomes"]) != episodes_per_shard:
        return None, f"holds {len(lengths)} episodes, expected {episodes_per_shard}"
    rows = {f: len(arrays[f]) for f in ROW_FIELDS}
    if set(rows.values()) != {int(lengths.sum())}:
        return None, f"has rows {rows} for episodes of {int(lengths.sum())} steps in all"
    return arrays, ""


def shard_episodes(num_samples: int, horizon: int) -> int:
    """Episodes per shard: `SHARD_EPISODES`, fewer for a dataset that fits in fewer episodes of a
    whole horizon (so a small one runs few episodes it will not keep)."""
    return max(1, min(SHARD_EPISODES, math.ceil(num_samples / horizon)))


def _open_work_dir(work_dir: Path, settings: dict) -> None:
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


class _Tally:
    """The shards' episodes, taken in order until they hold `num_samples` transitions: the kept
    episodes' outcomes, the west-exit check, and the progress bar."""

    def __init__(self, num_samples: int, seed: int, exits: tuple[str, ...], episodes_per_shard: int,
                 progress):
        self.num_samples, self.seed, self.exits = num_samples, seed, exits
        self.episodes_per_shard, self.progress = episodes_per_shard, progress
        self.kept = self.episodes = self.shards = 0
        self.outcomes: dict[str, int] = {}

    @property
    def full(self) -> bool:
        return self.kept >= self.num_samples

    def add(self, lengths: np.ndarray, outcomes: list[str]) -> None:
        """Count the next shard (shard `self.shards`)."""
        first = self.shards * self.episodes_per_shard
        for k, (length, ended) in enumerate(zip(lengths.tolist(), outcomes, strict=True), start=first):
            if self.full:
                break
            self.episodes += 1
            self.outcomes[ended] = self.outcomes.get(ended, 0) + 1
            if ended == FORBIDDEN_EXIT:
                raise ExpertDataError(f"roundabout data (seed {self.seed}): episode {k} (expert to the "
                                      f"{self.exits[k % len(self.exits)]} exit) left by the {FORBIDDEN_EXIT} "
                                      f"exit, which the offline data must never show")
            if self.progress is not None:
                self.progress.advance(min(self.kept + length, self.num_samples) - self.kept)
            self.kept += length
        self.shards += 1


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


def _run_shards(tally: _Tally, shard: dict, workers: int) -> None:
    """Fill `tally` shard by shard: each read from the work dir if there, else run (in this
    process for one worker, else in `workers` spawned processes). shard: `generate_shard`'s
    arguments but the index."""
    work_dir, episodes_per_shard = Path(shard["work_dir"]), shard["episodes_per_shard"]

    def stored(index: int) -> tuple[np.ndarray, list[str]] | None:
        path = shard_path(work_dir, index)
        if not path.is_file():
            return None
        arrays, problem = read_shard(path, episodes_per_shard)
        if arrays is None:
            _log.warning("%s %s; running the shard again", path, problem)
            path.unlink()
            return None
        return arrays["lengths"], arrays["outcomes"].tolist()

    if workers == 1:
        while not tally.full:
            found = stored(tally.shards)
            tally.add(*(found if found is not None else generate_shard(tally.shards, **shard)[1:]))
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
                    running.add(pool.submit(generate_shard, index, **shard))
                index += 1
                continue
            finished, running = wait(running, return_when=FIRST_COMPLETED)
            for future in finished:
                i, lengths, outcomes = future.result()  # raises what the shard raised
                ready[i] = (lengths, outcomes)


def generate_roundabout(num_samples: int, seed: int, exits: tuple[str, ...] = DATA_EXITS,
                        env_kwargs: dict | None = None, progress=None, workers: int = 1,
                        work_dir: str | os.PathLike | None = None,
                        episodes_per_shard: int | None = None) -> tuple[Transitions, dict]:
    """`num_samples` expert transitions, and a summary of the episodes kept (the cut last one
    included): {"episodes", "outcomes": {outcome: count}, "crash_fraction"}.

    env_kwargs: the `RoundaboutDrivingEnv` to drive (default `DEFAULT_ENV_KWARGS`); progress: an
    `activerl.progress` reporter or None; workers: processes running shards; work_dir: where the
    shards are kept, and found when resuming (left there for the caller to remove once the data is
    stored; default a temporary directory, removed); episodes_per_shard: default `shard_episodes`.
    The arrays do not depend on `workers`, `work_dir` or `episodes_per_shard` (module docstring).
    More than one worker spawns processes, which import the caller's `__main__` module: a script
    calling this needs an `if __name__ == "__main__":` guard.
    """
    if num_samples <= 0:
        raise ValueError(f"Expect `num_samples` to be positive, actually: {num_samples}")
    unknown = [e for e in exits if e not in EXIT_NODES]
    if unknown or not exits:
        raise ValueError(f"roundabout generator: exits {list(exits)} must be a non-empty list of "
                         f"{', '.join(EXIT_NODES)}")
    if FORBIDDEN_EXIT in exits:
        raise ValueError(f"roundabout generator: exits {list(exits)} include the {FORBIDDEN_EXIT} exit, "
                         f"which the offline data must never take")
    if workers < 1:
        raise ValueError(f"Expect `workers` to be at least 1, actually: {workers}")
    exits = tuple(exits)
    env_kwargs = dict(DEFAULT_ENV_KWARGS if env_kwargs is None else env_kwargs)
    if episodes_per_shard is None:
        episodes_per_shard = shard_episodes(num_samples, RoundaboutDrivingEnv(**env_kwargs).horizon)
    if episodes_per_shard < 1:
        raise ValueError(f"Expect `episodes_per_shard` to be at least 1, actually: {episodes_per_shard}")
    if work_dir is None:
        with tempfile.TemporaryDirectory(prefix="roundabout-shards-") as tmp:
            return generate_roundabout(num_samples, seed, exits, env_kwargs, progress, workers, tmp,
                                       episodes_per_shard)
    work_dir = Path(work_dir)
    _open_work_dir(work_dir, {"generator_version": GENERATOR_VERSION, "seed": seed, "exits": list(exits),
                              "env_kwargs": env_kwargs, "episodes_per_shard": episodes_per_shard})
    if progress is not None:
        progress.phase(f"generating roundabout ({' / '.join(exits)} exits, {workers} "
                       f"worker{'s' if workers > 1 else ''})", num_samples)
    tally = _Tally(num_samples, seed, exits, episodes_per_shard, progress)
    _run_shards(tally, {"seed": seed, "episodes_per_shard": episodes_per_shard, "exits": exits,
                        "env_kwargs": env_kwargs, "work_dir": str(work_dir)}, workers)
    crashed = tally.outcomes.get("crashed", 0)
    if crashed >= MAX_CRASH_FRACTION * tally.episodes:
        raise ExpertDataError(f"roundabout data (seed {seed}): the expert crashed in {crashed} of "
                              f"{tally.episodes} episodes ({100 * crashed / tally.episodes:.2f}%); the data "
                              f"needs fewer than {100 * MAX_CRASH_FRACTION:g}% (outcomes: {tally.outcomes})")
    t = _assemble(work_dir, tally.shards, num_samples, episodes_per_shard, seed)
    summary = {"episodes": tally.episodes, "outcomes": dict(sorted(tally.outcomes.items())),
               "crash_fraction": crashed / tally.episodes}
    return t, summary


def _assemble(work_dir: Path, shards: int, num_samples: int, episodes_per_shard: int,
              seed: int) -> Transitions:
    """Shards 0 .. shards - 1's rows in order, cut at `num_samples` (the cut episode timed out)."""
    n = num_samples
    out = {**_empty_rows(n), "episode_ids": np.empty(n, np.int64)}
    row = 0
    for index in range(shards):
        path = shard_path(work_dir, index)
        arrays, problem = read_shard(path, episodes_per_shard)
        if arrays is None:
            raise ValueError(f"roundabout data: shard {path} {problem}; delete it and generate again")
        lengths = arrays.pop("lengths")
        first = index * episodes_per_shard
        arrays["episode_ids"] = np.repeat(np.arange(first, first + len(lengths), dtype=np.int64), lengths)
        take = min(int(lengths.sum()), n - row)
        for field, column in out.items():
            column[row:row + take] = arrays[field][:take]
        row += take
    if row != n:
        raise AssertionError(f"roundabout data: shards 0-{shards - 1} hold {row} rows, expected {n}")
    if not (out["terminals"][-1] or out["timeouts"][-1]):
        out["timeouts"][-1] = True  # the cut last episode
    return Transitions(**out, source=f"<generated roundabout, {num_samples} samples, seed {seed}>")
