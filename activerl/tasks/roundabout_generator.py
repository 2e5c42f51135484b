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
    obs_buf = np.empty((horizon + 1, OBS_DIM), np.float32)
    act_buf = np.empty((horizon, 2), np.float32)
    rew_buf = np.empty(horizon, np.float32)
    sim_buf = np.empty((horizon, STATE_DIM), np.float64)
    parts: list[dict[str, np.ndarray]] = []
    outcomes: dict[str, int] = {}
    kept = 0
    if progress is not None:
        progress.phase(f"generating roundabout ({' / '.join(exits)} exits)", num_samples)
    while kept < num_samples:
        k = len(parts)
        obs_buf[0], _ = env.reset(seed=int(reset_rng.integers(2**31)))
        asked = exits[k % len(exits)]
        expert = RouteExpert(env, asked)
        expert.reset()
        for t in range(horizon):
            sim_buf[t] = env.sim_state()
            act_buf[t] = expert.act()
            obs_buf[t + 1], rew_buf[t], terminated, truncated, info = env.step(act_buf[t])
            if terminated or truncated:
                break
        n = t + 1
        ended = outcome(info)
        outcomes[ended] = outcomes.get(ended, 0) + 1
        if ended == FORBIDDEN_EXIT:
            raise ExpertDataError(f"roundabout data (seed {seed}): episode {k} (expert to the "
                                  f"{asked} exit) left by the {FORBIDDEN_EXIT} exit, which the "
                                  f"offline data must never show")
        parts.append({"obs": obs_buf[:n + 1].copy(), "act": act_buf[:n].copy(), "rew": rew_buf[:n].copy(),
                      "sim": sim_buf[:n].copy(), "terminated": bool(terminated)})
        if progress is not None:
            progress.advance(min(n, num_samples - kept))
        kept += n
    episodes = len(parts)
    crashed = outcomes.get("crashed", 0)
    if crashed >= MAX_CRASH_FRACTION * episodes:
        raise ExpertDataError(f"roundabout data (seed {seed}): the expert crashed in {crashed} of {episodes} "
                              f"episodes ({100 * crashed / episodes:.2f}%); the data needs fewer than "
                              f"{100 * MAX_CRASH_FRACTION:g}% (outcomes: {outcomes})")

    lengths = np.array([len(p["act"]) for p in parts])
    ends = [np.arange(n) == n - 1 for n in lengths]
    terminals = np.concatenate([e & p["terminated"] for e, p in zip(ends, parts, strict=True)])
    timeouts = np.concatenate([e & (not p["terminated"]) for e, p in zip(ends, parts, strict=True)])
    s = slice(0, num_samples)
    terminals, timeouts = terminals[s].copy(), timeouts[s].copy()
    if not (terminals[-1] or timeouts[-1]):
        timeouts[-1] = True  # the cut last episode
    t = Transitions(
        observations=np.concatenate([p["obs"][:-1] for p in parts])[s],
        actions=np.concatenate([p["act"] for p in parts])[s],
        rewards=np.concatenate([p["rew"] for p in parts])[s],
        next_observations=np.concatenate([p["obs"][1:] for p in parts])[s],
        terminals=terminals, timeouts=timeouts,
        episode_ids=np.repeat(np.arange(episodes, dtype=np.int64), lengths)[s],
        sim_states=np.concatenate([p["sim"] for p in parts])[s],
        source=f"<generated roundabout, {num_samples} samples, seed {seed}>",
    )
    summary = {"episodes": episodes, "outcomes": dict(sorted(outcomes.items())),
               "crash_fraction": crashed / episodes}
    return t, summary
