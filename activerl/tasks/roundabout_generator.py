"""The roundabout's offline data: the route expert from the south entry, to the north or east exit.

As the paper's CARLA data: an expert enters the roundabout from the south and leaves by the
east exit (+1) or the north exit (0), never by the west one (+5, the goal the data must not show).
Episode k asks the expert (`RouteExpert`, noiseless) for `exits[k % len(exits)]`; the env
(`RoundaboutDrivingEnv(traffic=True, start_noise=True)`) draws the ego's start on the south entry
from `START_NOISE` and highway-env's IDM traffic from the episode's reset seed. Episodes run to
their end (exit, crash, off the road or 25 s); they are kept in order until they hold
`num_samples` transitions, and the last one is cut to the exact size with `timeouts` on its last
row. `sim_states[t]` is the scene (`activerl.tasks.roundabout_state`) at `observations[t]`.

Two checks stop a generation with `ExpertDataError` naming the episode or the counts: an episode
that leaves by the west exit, and an expert that crashes in `MAX_CRASH_FRACTION` of the episodes or
more. The reset seeds come from `seed` alone, so the same seed gives byte-identical arrays.
"""

from __future__ import annotations

import numpy as np

from activerl.datasets.transitions import Transitions
from activerl.tasks.roundabout_env import EXIT_NODES, OBS_DIM, RoundaboutDrivingEnv
from activerl.tasks.roundabout_expert import RouteExpert
from activerl.tasks.roundabout_state import STATE_DIM

GENERATOR_VERSION = 1  # bump when the generator's output for a seed changes
DATA_EXITS = ("north", "east")  # the exits the expert is asked for, alternating
FORBIDDEN_EXIT = "west"  # the goal: never in the data
MAX_CRASH_FRACTION = 0.01  # the expert must crash in fewer episodes than this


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


def generate_roundabout(num_samples: int, seed: int, exits: tuple[str, ...] = DATA_EXITS,
                        env: RoundaboutDrivingEnv | None = None,
                        progress=None) -> tuple[Transitions, dict]:
    """`num_samples` expert transitions, and a summary of the episodes run (all of them, the cut
    last one included): {"episodes", "outcomes": {outcome: count}, "crash_fraction"}.

    env: the env to drive (default: the task's); progress: an `activerl.progress` reporter or None.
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
    env = RoundaboutDrivingEnv(traffic=True, start_noise=True) if env is None else env
    reset_rng = np.random.default_rng(np.random.SeedSequence(seed))
    horizon = env.horizon
    # Rows of whole episodes, written in place; room for the last one to run past num_samples.
    size = num_samples + horizon
    obs = np.empty((size, OBS_DIM), np.float32)
    next_obs = np.empty((size, OBS_DIM), np.float32)
    actions = np.empty((size, 2), np.float32)
    rewards = np.empty(size, np.float32)
    sims = np.empty((size, STATE_DIM), np.float64)
    terminals = np.zeros(size, bool)
    timeouts = np.zeros(size, bool)
    episode_ids = np.empty(size, np.int64)
    outcomes: dict[str, int] = {}
    kept = episodes = 0
    if progress is not None:
        progress.phase(f"generating roundabout ({' / '.join(exits)} exits)", num_samples)
    while kept < num_samples:
        k = episodes
        o, _ = env.reset(seed=int(reset_rng.integers(2**31)))
        asked = exits[k % len(exits)]
        expert = RouteExpert(env, asked)
        expert.reset()
        for t in range(kept, kept + horizon):
            obs[t], sims[t] = o, env.sim_state()
            actions[t] = expert.act()
            o, rewards[t], terminated, truncated, info = env.step(actions[t])
            next_obs[t] = o
            if terminated or truncated:
                break
        terminals[t], timeouts[t] = terminated, not terminated
        episode_ids[kept:t + 1] = k
        episodes += 1
        ended = outcome(info)
        outcomes[ended] = outcomes.get(ended, 0) + 1
        if ended == FORBIDDEN_EXIT:
            raise ExpertDataError(f"roundabout data (seed {seed}): episode {k} (expert to the "
                                  f"{asked} exit) left by the {FORBIDDEN_EXIT} exit, which the "
                                  f"offline data must never show")
        if progress is not None:
            progress.advance(min(t + 1, num_samples) - kept)
        kept = t + 1
    crashed = outcomes.get("crashed", 0)
    if crashed >= MAX_CRASH_FRACTION * episodes:
        raise ExpertDataError(f"roundabout data (seed {seed}): the expert crashed in {crashed} of {episodes} "
                              f"episodes ({100 * crashed / episodes:.2f}%); the data needs fewer than "
                              f"{100 * MAX_CRASH_FRACTION:g}% (outcomes: {outcomes})")

    n = num_samples
    if not (terminals[n - 1] or timeouts[n - 1]):
        timeouts[n - 1] = True  # the cut last episode
    t = Transitions(
        observations=obs[:n].copy(), actions=actions[:n].copy(), rewards=rewards[:n].copy(),
        next_observations=next_obs[:n].copy(), terminals=terminals[:n].copy(), timeouts=timeouts[:n].copy(),
        episode_ids=episode_ids[:n].copy(), sim_states=sims[:n].copy(),
        source=f"<generated roundabout, {num_samples} samples, seed {seed}>",
    )
    summary = {"episodes": episodes, "outcomes": dict(sorted(outcomes.items())),
               "crash_fraction": crashed / episodes}
    return t, summary
