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
shards side by side (`activerl.datasets.episode_shards`). The dataset is the shards' episodes in
order, cut at `num_samples`: the same arrays however many workers ran, however many times it was
stopped, and whatever the shard size.

Two checks stop a generation with `ExpertDataError` naming the episode or the counts: an episode
that leaves by the west exit, and an expert that crashes in `MAX_CRASH_FRACTION` of the episodes or
more. Both look only at the episodes the dataset keeps (a shard's episodes past the cut are not
data). The same seed gives byte-identical arrays.
"""

from __future__ import annotations

import functools
import os

import numpy as np

from activerl.datasets.episode_shards import (
    ROW_FIELDS,
    SHARD_SETTINGS,  # noqa: F401  (the work dir's settings file, named here for the tests)
    OutcomeTally,
    empty_rows,
    fitted_shard_episodes,
    generate_in_shards,
    shard_path,  # noqa: F401
    write_shard,
)
from activerl.datasets.transitions import Transitions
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
# A shard's arrays: rows of its episodes, plus one `lengths` and `outcomes` entry per episode.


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


def _rows(n: int) -> dict[str, np.ndarray]:
    return empty_rows(n, OBS_DIM, 2, STATE_DIM)


def run_episodes(env: RoundaboutDrivingEnv, seeds: list[int], first: int,
                 exits: tuple[str, ...]) -> dict[str, np.ndarray]:
    """Episodes first, first + 1, ... (episode k reset with seeds[k - first], the expert asked for
    exits[k % len(exits)]), each run to its end: their rows (`ROW_FIELDS`), with `lengths` and
    `outcomes` per episode."""
    horizon = env.horizon
    size = len(seeds) * horizon  # room for every episode to run its whole horizon
    rows = _rows(size)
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


def generate_shard(index: int, seed: int, episodes_per_shard: int, exits: tuple[str, ...],
                   env_kwargs: dict, work_dir: str | os.PathLike) -> tuple[int, np.ndarray, list[str]]:
    """Run shard `index` in a fresh env and write it to `shard_path(work_dir, index)` (atomically);
    returns (index, its episodes' lengths, their outcomes)."""
    first = index * episodes_per_shard
    arrays = run_episodes(RoundaboutDrivingEnv(**env_kwargs), episode_seeds(seed, first, episodes_per_shard),
                          first, exits)
    return write_shard(work_dir, index, arrays)


def shard_episodes(num_samples: int, horizon: int) -> int:
    """Episodes per shard: `SHARD_EPISODES`, fewer for a dataset that fits in fewer episodes of a
    whole horizon (so a small one runs few episodes it will not keep)."""
    return fitted_shard_episodes(num_samples, horizon, SHARD_EPISODES)


class _Tally(OutcomeTally):
    """The kept episodes' outcomes (`OutcomeTally`), and the two checks on them: no west exit, and
    crashes in fewer than `MAX_CRASH_FRACTION` of them."""

    def __init__(self, num_samples: int, seed: int, exits: tuple[str, ...], progress):
        super().__init__(num_samples, progress)
        self.seed, self.exits = seed, exits

    def check_episode(self, episode: int, outcome: str) -> None:
        if outcome == FORBIDDEN_EXIT:
            asked = self.exits[episode % len(self.exits)]
            raise ExpertDataError(f"roundabout data (seed {self.seed}): episode {episode} (expert to the "
                                  f"{asked} exit) left by the {FORBIDDEN_EXIT} exit, which the offline data "
                                  f"must never show")

    def check_full(self) -> None:
        crashed = self.outcomes.get("crashed", 0)
        if crashed >= MAX_CRASH_FRACTION * self.episodes:
            raise ExpertDataError(
                f"roundabout data (seed {self.seed}): the expert crashed in {crashed} of {self.episodes} "
                f"episodes ({100 * crashed / self.episodes:.2f}%); the data needs fewer than "
                f"{100 * MAX_CRASH_FRACTION:g}% (outcomes: {self.outcomes})")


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
    tally = _Tally(num_samples, seed, exits, progress)
    run_shard = functools.partial(generate_shard, seed=seed, episodes_per_shard=episodes_per_shard,
                                  exits=exits, env_kwargs=env_kwargs)
    # what the shards depend on (shards made otherwise are removed)
    settings = {"generator_version": GENERATOR_VERSION, "seed": seed, "exits": list(exits),
                "env_kwargs": env_kwargs, "episodes_per_shard": episodes_per_shard}
    out = generate_in_shards(
        tally, run_shard, work_dir, settings, episodes_per_shard, _rows, workers,
        f"generating roundabout ({' / '.join(exits)} exits, {workers} worker{'s' if workers > 1 else ''})",
        "roundabout data", temp_prefix="roundabout-shards-")
    t = Transitions(**out, source=f"<generated roundabout, {num_samples} samples, seed {seed}>")
    summary = {"episodes": tally.episodes, "outcomes": dict(sorted(tally.outcomes.items())),
               "crash_fraction": tally.outcomes.get("crashed", 0) / tally.episodes}
    return t, summary
